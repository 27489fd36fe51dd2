// SPDX-License-Identifier: MIT
// The HSH least-squares machinery of the fit: basis matrices, the regularised projection
// with the Lambert prior, the closed-form leave-one-out error and the edge holdout.
#include "hsh_fit.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "screenlit/hsh.h"

namespace screenlit {

Eigen::MatrixXd BasisMatrix(const std::vector<Vec3>& dirs, int order) {
    const int T = HshTerms(order);
    Eigen::MatrixXd A(dirs.size(), T);
    std::vector<double> b(static_cast<size_t>(T));
    for (size_t i = 0; i < dirs.size(); ++i) {
        HshBasis(order, dirs[i], b.data());
        for (int k = 0; k < T; ++k)
            A(Eigen::Index(i), k) = b[size_t(k)];
    }
    return A;
}

// The penalty W = s·(λ·R + μ·I) of the fit: R = diag((l(l+1))²)/(n(n+1))² penalises high
// orders, μ pulls every coefficient; s = tr(AᵀA)/T makes both scale-free. The prior the
// penalty pulls towards is the pixel's Lambertian lobe (see FitCapture).
Eigen::MatrixXd Penalty(const Eigen::MatrixXd& AtA, int order, double lambda, double mu) {
    const int T = int(AtA.cols());
    Eigen::MatrixXd W = Eigen::MatrixXd::Zero(T, T);
    const double s = AtA.trace() / T, top = double(order * (order + 1)) * (order * (order + 1));
    for (int l = 0; l <= order; ++l)
        for (int m = -l; m <= l; ++m)
            W(l * (l + 1) + m, l * (l + 1) + m) = s * (lambda * double(l * (l + 1)) * (l * (l + 1)) / top + mu);
    return W;
}

// P = (AᵀA + W)⁻¹Aᵀ and, optionally, the prior gain Q = (AᵀA + W)⁻¹W: the regularised
// fit is c = P·y + Q·c_prior.
Eigen::MatrixXd Projection(const Eigen::MatrixXd& A, int order, double lambda, double mu,
                           Eigen::MatrixXd* prior_gain) {
    const Eigen::MatrixXd AtA = A.transpose() * A;
    const Eigen::MatrixXd W = Penalty(AtA, order, lambda, mu);
    // Complete orthogonal decomposition: a stable solve even when AᵀA is near singular.
    const auto dec = (AtA + W).completeOrthogonalDecomposition();
    if (prior_gain)
        *prior_gain = dec.solve(W);
    return dec.solve(A.transpose());
}

// G (T×3): the HSH coefficients of the linear lobe l ↦ n·l over the hemisphere, so that
// a Lambertian pixel ρ·(n·l) has coefficients ρ·G·n (exact for the linear lobe; the
// clamp max(0, n·l) matters only near the horizon opposite a tilted normal).
Eigen::MatrixXd LambertLobe(int order) {
    const int T = HshTerms(order), N = 180;
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(T, 3);
    std::vector<double> b(static_cast<size_t>(T));
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < 2 * N; ++j) {
            const double th = (i + 0.5) * (kPi / 2) / N, ph = (j + 0.5) * kPi / N;
            const double w = std::sin(th) * (kPi / 2 / N) * (kPi / N);
            const Vec3 l(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            HshBasis(order, l, b.data());
            for (int k = 0; k < T; ++k) {
                G(k, 0) += w * b[size_t(k)] * l.x;
                G(k, 1) += w * b[size_t(k)] * l.y;
                G(k, 2) += w * b[size_t(k)] * l.z;
            }
        }
    return G;
}

int BestFeasibleOrder(size_t n) {
    int o = 0;
    while (o + 1 <= kMaxHshOrder && size_t(HshTerms(o + 1)) <= n)
        ++o;
    return o;
}


std::vector<double> HshProjection(const std::vector<Vec3>& dirs, int order, double lambda) {
    Eigen::MatrixXd P = Projection(BasisMatrix(dirs, order), order, lambda);
    std::vector<double> out(size_t(P.size()));
    for (Eigen::Index r = 0; r < P.rows(); ++r)
        for (Eigen::Index c = 0; c < P.cols(); ++c)
            out[size_t(r * P.cols() + c)] = P(r, c);
    return out;
}

Eigen::MatrixXd SampleGram(const std::vector<Vec3>& dirs, int order, const float* samples, size_t cols,
                           const float* prior) {
    // Ridge towards a prior c₀ is plain ridge on y − A·c₀: the closed forms apply to those.
    const Eigen::Index N = Eigen::Index(dirs.size());
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Y(samples, N, Eigen::Index(cols));
    Eigen::MatrixXd Yd = Y.cast<double>();
    if (prior) {
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> C0(
            prior, Eigen::Index(HshTerms(order)), Eigen::Index(cols));
        Yd -= BasisMatrix(dirs, order) * C0.cast<double>();
    }
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(N, N);
    S.selfadjointView<Eigen::Lower>().rankUpdate(Yd);
    return S.selfadjointView<Eigen::Lower>();
}

double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, double mu, const Eigen::MatrixXd& gram,
                    size_t cols) {
    // The residuals E = (I − H)·Y of the hat matrix H: Σ_cols E_i² = ((I − H)·S·(I − H)ᵀ)_ii.
    const Eigen::MatrixXd A = BasisMatrix(dirs, order);
    const Eigen::MatrixXd H = A * Projection(A, order, lambda, mu);  // hat matrix, N×N
    const Eigen::Index N = H.rows();
    const Eigen::MatrixXd R = Eigen::MatrixXd::Identity(N, N) - H;
    const Eigen::MatrixXd RS = R * gram;
    double sum = 0.0;
    for (Eigen::Index i = 0; i < N; ++i) {
        const double d = std::max(1e-6, 1.0 - H(i, i));
        sum += std::max(0.0, RS.row(i).dot(R.row(i))) / (d * d);
    }
    return std::sqrt(sum / (double(N) * double(cols)));
}

double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                    double mu, const float* prior) {
    return HshLoocvRmse(dirs, order, lambda, mu, SampleGram(dirs, order, samples, cols, prior), cols);
}

// Extrapolation error of an (order, λ, μ) fit: fitted to the inner ¾ of the lights (by
// angle from their mean direction), predicting the outer ¼ — the lights at the edge of
// the sampled region, the nearest the data has to lights beyond it. Same units as
// `samples`. When the inner lights are fewer than the terms (19 dome lights, order 3: 15
// inner lights for 16 terms), the fit needs the penalty to be determined: λ is raised to at
// least 10⁻³ (the smallest non-zero λ the choice tries) — the model as regularised as those
// lights require; < 0 only with fewer than 5 inner lights.
double EdgeHoldoutRmse(const std::vector<Vec3>& dirs, int order, double lambda, double mu, const Eigen::MatrixXd& gram,
                       size_t cols) {
    const size_t N = dirs.size(), T = size_t(HshTerms(order));
    Vec3 mean;
    for (const Vec3& d : dirs)
        mean += d;
    const Vec3 c = Normalize(mean);
    std::vector<size_t> idx(N);
    for (size_t i = 0; i < N; ++i)
        idx[i] = i;
    std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return Dot(dirs[a], c) > Dot(dirs[b], c); });
    const size_t inner = N - std::max<size_t>(1, N / 4);
    if (inner < 5)
        return -1.0;
    if (inner < T + 1)
        lambda = std::max(lambda, 1e-3);
    std::vector<Vec3> din, dout;
    for (size_t k = 0; k < N; ++k)
        (k < inner ? din : dout).push_back(dirs[idx[k]]);
    // E = Y_out − B·P·Y_in = M·Y, M's columns the lights in their own order: Σ E² = tr(M·S·Mᵀ).
    const Eigen::MatrixXd Ain = BasisMatrix(din, order);
    const Eigen::MatrixXd BP = BasisMatrix(dout, order) * Projection(Ain, order, lambda, mu);
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(Eigen::Index(N - inner), Eigen::Index(N));
    for (size_t k = 0; k < N; ++k) {
        if (k < inner)
            M.col(Eigen::Index(idx[k])) = -BP.col(Eigen::Index(k));
        else
            M(Eigen::Index(k - inner), Eigen::Index(idx[k])) = 1.0;
    }
    const double sq = std::max(0.0, (M * gram).cwiseProduct(M).sum());
    return std::sqrt(sq / (double(N - inner) * double(cols)));
}

double EdgeHoldoutRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                       double mu, const float* prior) {
    return EdgeHoldoutRmse(dirs, order, lambda, mu, SampleGram(dirs, order, samples, cols, prior), cols);
}

}  // namespace screenlit
