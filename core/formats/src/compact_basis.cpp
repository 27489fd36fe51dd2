// SPDX-License-Identifier: MIT
#include "compact_basis.h"

#include <algorithm>
#include <cmath>

#include "hsh_fit.h"
#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/relight.h"

namespace screenlit {

namespace {

// (S ⊗ I₃) for the t·3 + c layout of a coefficient vector: S acts on each channel alone.
Eigen::MatrixXd PerChannel(const Eigen::MatrixXd& S) {
    const Eigen::Index T = S.rows();
    Eigen::MatrixXd W = Eigen::MatrixXd::Zero(3 * T, 3 * T);
    for (Eigen::Index t = 0; t < T; ++t)
        for (Eigen::Index s = 0; s < T; ++s)
            for (int c = 0; c < 3; ++c)
                W(t * 3 + c, s * 3 + c) = S(t, s);
    return W;
}

}  // namespace

Eigen::MatrixXd RelitMetric(const RexrHeader& h) {
    const int T = h.Terms();
    // The model's own basis (HSH, or the PTM biquadratic); no rows for .rti/.ptm sources.
    std::vector<double> w(static_cast<size_t>(T));
    Eigen::MatrixXd A(Eigen::Index(h.light_directions.size()), T);
    for (size_t i = 0; i < h.light_directions.size(); ++i) {
        ModelBasis(h, h.light_directions[i], w.data());
        A.row(Eigen::Index(i)) = Eigen::Map<const Eigen::RowVectorXd>(w.data(), T);
    }
    Eigen::MatrixXd M = A.transpose() * A / double(std::max<Eigen::Index>(1, A.rows()));
    // The hemisphere, Fibonacci-spread, weighted by how much of the relit value is HSH.
    Eigen::MatrixXd D = Eigen::MatrixXd::Zero(T, T);
    double sum = 0.0;
    const int n = 2000;
    for (int i = 0; i < n; ++i) {
        const double z = 1.0 - (i + 0.5) / n, r = std::sqrt(std::max(0.0, 1.0 - z * z));
        const double phi = i * kPi * (3.0 - std::sqrt(5.0));
        const Vec3 l(r * std::cos(phi), r * std::sin(phi), z);
        const double a = BlendAlpha(h, l), wt = (1.0 - a) * (1.0 - a);
        if (wt <= 0.0)
            continue;
        ModelBasis(h, l, w.data());
        const Eigen::Map<const Eigen::VectorXd> hv(w.data(), T);
        D += wt * hv * hv.transpose();
        sum += wt;
    }
    if (sum > 0.0)
        M = A.rows() ? Eigen::MatrixXd(0.5 * M + 0.5 * D / sum) : Eigen::MatrixXd(D / sum);
    M += 1e-6 * M.trace() / T * Eigen::MatrixXd::Identity(T, T);
    return M;
}

CompactPca ComputeCompactPca(const Eigen::MatrixXd& M, const std::vector<float>& z, size_t n, int terms) {
    const int Dm = 3 * terms;
    if (n < 1 || z.size() != n * size_t(Dm))
        throw Error("internal error: no pixels for the compact basis");
    CompactPca pca;
    pca.terms = terms;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> me(M);
    Eigen::VectorXd ev = me.eigenvalues().cwiseMax(1e-12 * me.eigenvalues().maxCoeff());
    pca.S = me.eigenvectors() * ev.cwiseSqrt().asDiagonal() * me.eigenvectors().transpose();
    pca.S_inv = me.eigenvectors() * ev.cwiseSqrt().cwiseInverse().asDiagonal() * me.eigenvectors().transpose();
    const Eigen::MatrixXd W = PerChannel(pca.S);
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Z(z.data(), Eigen::Index(n), Dm);
    const Eigen::MatrixXd Y = Z.cast<double>() * W.transpose();  // n × 3T, rows y_j = W z_j
    pca.mean = Y.colwise().mean().transpose();
    const Eigen::MatrixXd Yc = Y.rowwise() - pca.mean.transpose();
    const Eigen::MatrixXd cov = Yc.transpose() * Yc / double(n);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ce(cov);
    pca.variance = ce.eigenvalues().reverse().cwiseMax(0.0);
    pca.U = ce.eigenvectors().rowwise().reverse();
    // A sign per component that does not depend on the solver: the largest entry positive.
    for (int k = 0; k < Dm; ++k) {
        Eigen::Index at;
        pca.U.col(k).cwiseAbs().maxCoeff(&at);
        if (pca.U(at, k) < 0)
            pca.U.col(k) *= -1.0;
    }
    return pca;
}

Eigen::VectorXd ComponentNoise(const CompactPca& pca, const Eigen::MatrixXd& P, double sigma2) {
    const int T = pca.terms, Dm = 3 * T;
    const Eigen::MatrixXd SP = pca.S * P;
    const Eigen::MatrixXd C = SP * SP.transpose();  // S·P·Pᵀ·S, T×T
    Eigen::VectorXd noise(Dm);
    Eigen::VectorXd u(T);
    for (int k = 0; k < Dm; ++k) {
        double v = 0.0;
        for (int c = 0; c < 3; ++c) {
            for (int t = 0; t < T; ++t)
                u(t) = pca.U(t * 3 + c, k);
            v += u.dot(C * u);
        }
        noise(k) = sigma2 * v;
    }
    return noise;
}

std::vector<double> TruncationTail(const CompactPca& pca, const Eigen::VectorXd* noise) {
    const Eigen::Index Dm = pca.variance.size();
    std::vector<double> part(static_cast<size_t>(Dm));
    for (Eigen::Index k = 0; k < Dm; ++k)
        part[size_t(k)] = std::max(0.0, pca.variance(k) - (noise ? (*noise)(k) : 0.0));
    std::vector<double> tail(size_t(Dm) + 1, 0.0);
    double sum = 0.0;
    for (Eigen::Index k = Dm - 1; k >= 0; --k) {
        sum += part[size_t(k)];
        tail[size_t(k)] = 255.0 * std::sqrt(sum / 3.0);
    }
    return tail;
}

int ChooseComponents(const std::vector<double>& signal_tail, double loocv_error, int k_max) {
    const double tau = std::min(kTruncationError, 0.25 * loocv_error);
    for (int k = 1; k < k_max; ++k)
        if (size_t(k) < signal_tail.size() && signal_tail[size_t(k)] <= tau)
            return k;
    return std::max(1, k_max);
}

double QuantizationError(double cv_error) {
    return std::clamp(std::sqrt(2.0 * std::max(0.0, cv_error) * kQuantTolerance), kMinQuantError, kMaxQuantError);
}

double EncodeCompactBand(const CompactEncoder& enc, const RexrHeader& h, const Eigen::MatrixXd& M, RexrBand& b) {
    const CompactModel& cm = enc.model;
    const int T = h.Terms(), Dm = 3 * T, K = cm.components;
    const size_t px = b.Pixels();
    if (b.coeff.size() != size_t(Dm) * px || b.albedo.size() != 3 * px || b.components != K ||
        b.planes.size() != size_t(K) * px)
        throw Error("internal error: a band to encode without its coefficients, albedo or planes");
    const Eigen::MatrixXf Mf = M.cast<float>();
    Eigen::Map<const Eigen::VectorXf> mean(cm.mean.data(), Dm);
    Eigen::Map<const Eigen::MatrixXf> B(cm.basis.data(), Dm, K);
    std::vector<double> err(size_t(b.rows), 0.0);
    ParallelFor(0, b.rows, [&](int64_t r) {
        Eigen::VectorXf z(Dm), p(K), zh(Dm), d(T);
        for (int x = 0; x < b.width; ++x) {
            const size_t q = size_t(r) * b.width + x;
            float chi[3];
            for (int c = 0; c < 3; ++c)
                b.albedo[size_t(c) * px + q] = QuantizeToStep(b.albedo[size_t(c) * px + q], cm.albedo_step);
            ChromaFactors(b.albedo[q], b.albedo[px + q], b.albedo[2 * px + q], cm.chroma_epsilon, chi);
            for (int t = 0; t < T; ++t)
                for (int c = 0; c < 3; ++c)
                    z(t * 3 + c) = b.coeff[(size_t(t) * 3 + c) * px + q] / chi[c];
            p.noalias() = enc.analysis * z - enc.offset;
            TruncatePlanes(enc, p.data());
            for (int k = 0; k < K; ++k)
                b.planes[size_t(k) * px + q] = p(k) = QuantizeToStep(p(k), cm.step);
            zh.noalias() = mean + B * p;
            double e = 0.0;
            for (int c = 0; c < 3; ++c) {
                for (int t = 0; t < T; ++t)
                    d(t) = chi[c] * (zh(t * 3 + c) - z(t * 3 + c));
                e += double(d.dot(Mf * d));
            }
            err[size_t(r)] += e;
        }
    });
    FinishCompactBand(h, b);
    double sum = 0.0;
    for (double e : err)
        sum += e;
    return sum;
}

void TruncatePlanes(const CompactEncoder& enc, float* v) {
    if (!(enc.tail_sq > 0.0f) || enc.zero.size() != enc.analysis.rows())
        return;
    double tail = 0.0;
    for (Eigen::Index k = enc.zero.size() - 1; k >= 0; --k) {
        const double d = double(v[k]) - enc.zero(k);
        tail += d * d;
        if (tail > enc.tail_sq)
            return;
        v[k] = enc.zero(k);
    }
}

CompactEncoder MakeCompactEncoder(const CompactPca& pca, int components, double error, float chroma_epsilon,
                                  const std::vector<float>& z, size_t n) {
    const int T = pca.terms, Dm = 3 * T, K = components;
    if (K < 1 || K > std::min(Dm, kRexrMaxComponents))
        throw Error("internal error: compact components out of range");
    const Eigen::MatrixXd W = PerChannel(pca.S), Winv = PerChannel(pca.S_inv);
    const Eigen::MatrixXd Uk = pca.U.leftCols(K);
    CompactEncoder enc;
    enc.analysis = (Uk.transpose() * W).cast<float>();
    enc.offset = (Uk.transpose() * pca.mean).cast<float>();
    CompactModel& m = enc.model;
    m.components = K;
    const Eigen::VectorXd mean = Winv * pca.mean;
    const Eigen::MatrixXd basis = Winv * Uk;
    m.mean.resize(size_t(Dm));
    m.basis.resize(size_t(K) * Dm);
    for (int j = 0; j < Dm; ++j) {
        m.mean[size_t(j)] = float(mean(j));
        for (int k = 0; k < K; ++k)
            m.basis[size_t(k) * Dm + j] = float(basis(j, k));
    }
    // K planes each rounded uniformly (variance q²/12) add q·√(K/36) of relit RMS per channel
    // in the metric (the components are orthonormal there).
    m.step = NearestPowerOfTwo(6.0 * error / (255.0 * std::sqrt(double(K))));
    m.albedo_step = NearestPowerOfTwo(std::sqrt(12.0) * 0.5 * error / 255.0);
    m.normal_step = 1.0f / 512.0f;  // each component within 2⁻¹⁰: the direction within 0.097°
    m.chroma_epsilon = chroma_epsilon;
    // The shifts: each plane's minimum over the sample, down to a multiple of its step.
    enc.zero = Eigen::VectorXf::Zero(K);
    enc.tail_sq = float(1.5 * (error / 255.0) * (error / 255.0));  // TruncatePlanes: error/√2 per channel
    if (n && z.size() >= n * size_t(Dm)) {
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Z(z.data(), Eigen::Index(n), Dm);
        const Eigen::MatrixXf P = (Z * enc.analysis.transpose()).rowwise() - enc.offset.transpose();  // n × K
        for (int k = 0; k < K; ++k) {
            const double shift = std::ceil(-double(P.col(k).minCoeff()) / m.step) * m.step;
            enc.offset(k) -= float(shift);
            enc.zero(k) = float(shift);
            for (int j = 0; j < Dm; ++j)  // mean' = mean − Σ_k shift_k·basis_k
                m.mean[size_t(j)] -= float(shift) * m.basis[size_t(k) * Dm + j];
        }
    }
    return enc;
}

}  // namespace screenlit
