// SPDX-License-Identifier: MIT
#include "screenlit/fit.h"

#include <Eigen/Dense>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <numeric>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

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

Eigen::MatrixXd Projection(const Eigen::MatrixXd& A, int order, double lambda) {
    const int T = int(A.cols());
    Eigen::MatrixXd AtA = A.transpose() * A;
    if (lambda > 0.0) {
        const double s = AtA.trace() / T, top = double(order * (order + 1)) * (order * (order + 1));
        for (int l = 1; l <= order; ++l)
            for (int m = -l; m <= l; ++m)
                AtA(l * (l + 1) + m, l * (l + 1) + m) += lambda * s * double(l * (l + 1)) * (l * (l + 1)) / top;
    }
    // Complete orthogonal decomposition: a stable solve even when AᵀA is near singular.
    return AtA.completeOrthogonalDecomposition().solve(A.transpose());
}

int BestFeasibleOrder(size_t n) {
    int o = 0;
    while (o + 1 <= kMaxHshOrder && size_t(HshTerms(o + 1)) <= n)
        ++o;
    return o;
}

}  // namespace

std::vector<double> HshProjection(const std::vector<Vec3>& dirs, int order, double lambda) {
    Eigen::MatrixXd P = Projection(BasisMatrix(dirs, order), order, lambda);
    std::vector<double> out(size_t(P.size()));
    for (Eigen::Index r = 0; r < P.rows(); ++r)
        for (Eigen::Index c = 0; c < P.cols(); ++c)
            out[size_t(r * P.cols() + c)] = P(r, c);
    return out;
}

double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols) {
    const Eigen::MatrixXd A = BasisMatrix(dirs, order);
    const Eigen::MatrixXd H = A * Projection(A, order, lambda);  // hat matrix, N×N
    const Eigen::Index N = H.rows();
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Y(samples, N, Eigen::Index(cols));
    const Eigen::MatrixXd E = (Eigen::MatrixXd::Identity(N, N) - H) * Y.cast<double>();
    double sum = 0.0;
    for (Eigen::Index i = 0; i < N; ++i) {
        const double d = std::max(1e-6, 1.0 - H(i, i));
        sum += E.row(i).squaredNorm() / (d * d);
    }
    return std::sqrt(sum / (double(N) * double(cols)));
}

LambertPixel PhotometricStereo(const std::vector<Vec3>& dirs, const float* rgb) {
    const size_t N = dirs.size();
    LambertPixel out;
    std::vector<size_t> idx(N);
    std::iota(idx.begin(), idx.end(), 0);
    auto lum = [&](size_t i) { return (rgb[i * 3] + rgb[i * 3 + 1] + rgb[i * 3 + 2]) / 3.0; };
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return lum(a) < lum(b); });
    size_t lo = 0, hi = N;
    if (N >= 10) {
        lo = size_t(std::floor(0.2 * N));
        hi = N - size_t(std::floor(0.1 * N));
    }
    std::vector<size_t> keep(idx.begin() + lo, idx.begin() + hi);
    Vec3 n;
    for (int pass = 0; pass < 2; ++pass) {
        Eigen::Matrix3d G = Eigen::Matrix3d::Zero();
        Eigen::Vector3d b = Eigen::Vector3d::Zero();
        for (size_t i : keep) {
            const Eigen::Vector3d s(dirs[i].x, dirs[i].y, dirs[i].z);
            G += s * s.transpose();
            b += s * lum(i);
        }
        Eigen::LDLT<Eigen::Matrix3d> ldlt(G);
        if (keep.size() < 3 || ldlt.info() != Eigen::Success || std::fabs(G.determinant()) < 1e-12)
            return out;
        const Eigen::Vector3d g = ldlt.solve(b);
        if (!(g.norm() > 1e-12))
            return out;
        n = Vec3(g.x(), g.y(), g.z()) / g.norm();
        if (pass == 0) {  // attached shadows carry no information: drop them and refit
            std::vector<size_t> k2;
            for (size_t i : keep)
                if (Dot(n, dirs[i]) > 0.05)
                    k2.push_back(i);
            if (k2.size() < 3 || k2.size() == keep.size())
                break;
            keep.swap(k2);
        }
    }
    double den = 0.0, num[3] = {0, 0, 0};
    for (size_t i : keep) {
        const double c = std::max(0.0, Dot(n, dirs[i]));
        den += c * c;
        for (int ch = 0; ch < 3; ++ch)
            num[ch] += rgb[i * 3 + ch] * c;
    }
    if (!(den > 0.0))
        return out;
    out.normal = n;
    for (int ch = 0; ch < 3; ++ch)
        out.albedo[ch] = float(num[ch] / den);
    out.ok = true;
    return out;
}

FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out, const ProgressFn& progress) {
    const size_t N = set.lights.size();
    if (N < 4)
        throw Error(set.source + ": " + std::to_string(N) + " photos; an HSH fit needs at least 4 (order 1)");
    std::vector<Vec3> dirs;
    std::vector<std::string> files;
    for (const LightSample& l : set.lights) {
        dirs.push_back(l.direction);
        files.push_back(set.Resolve(l.file));
    }
    if (opt.order != 0) {
        if (opt.order < 1 || opt.order > kMaxHshOrder)
            throw Error("--order: " + std::to_string(opt.order) + " out of range [1, " + std::to_string(kMaxHshOrder) + "]");
        if (size_t(HshTerms(opt.order)) > N)
            throw Error(set.source + ": order " + std::to_string(opt.order) + " needs at least " +
                        std::to_string(HshTerms(opt.order)) + " photos; this capture has " + std::to_string(N) +
                        " (order " + std::to_string(BestFeasibleOrder(N)) + " fits)");
    }
    // Never overwrite an input.
    {
        std::vector<std::string> inputs = files;
        inputs.push_back(set.source);
        if (!set.black_frame.empty())
            inputs.push_back(set.Resolve(set.black_frame));
        RefuseToOverwriteInput(out, inputs);
    }
    if (!opt.force && std::filesystem::exists(out))
        throw Error(out + ": already exists (use --force to replace it)");

    PhotoStack stack(files, opt.encoding);
    std::unique_ptr<PhotoStack> black;
    if (!set.black_frame.empty()) {
        black = std::make_unique<PhotoStack>(std::vector<std::string>{set.Resolve(set.black_frame)}, opt.encoding);
        if (black->Width() != stack.Width() || black->Height() != stack.Height())
            throw Error(set.Resolve(set.black_frame) + ": black frame size differs from the photos'");
    }
    const int W = stack.Width(), H = stack.Height();
    const int align = std::max(16, stack.RowAlignment());
    int band_rows = int(std::max<size_t>(1, opt.band_bytes / (N * size_t(W) * 3 * sizeof(float))));
    band_rows = std::max(align, band_rows / align * align);
    band_rows = std::min(band_rows, H);

    // Band buffers: samples[light][pixel*3+c].
    std::vector<float> samples, black_rows;
    auto read_band = [&](int y0, int rows) {
        const size_t cols = size_t(W) * rows * 3;
        samples.resize(N * cols);
        if (black) {
            black_rows.resize(cols);
            black->ReadRows(0, y0, rows, black_rows.data());
        }
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            float* row = &samples[size_t(i) * cols];
            stack.ReadRows(size_t(i), y0, rows, row);
            const float inv = float(1.0 / set.lights[size_t(i)].intensity);
            for (size_t k = 0; k < cols; ++k)
                row[k] = (row[k] - (black ? black_rows[k] : 0.0f)) * inv;
        });
    };

    const size_t total_work = size_t(H);
    size_t done_rows = 0;
    read_band(0, band_rows);
    if (progress)
        progress(0, total_work);

    // Choose order and λ by leave-one-out cross-validation on a subsample of the first band.
    FitReport rep;
    rep.width = W;
    rep.height = H;
    rep.photos = N;
    rep.encoding = stack.EncodingName(0);
    {
        const size_t cols = size_t(W) * band_rows * 3;
        const size_t want = std::min<size_t>(cols, 6000);
        std::vector<float> sub(N * want);
        for (size_t j = 0; j < want; ++j) {
            const size_t src = (j * 2654435761u) % cols;  // spread over the band
            for (size_t i = 0; i < N; ++i)
                sub[i * want + j] = samples[i * cols + src];
        }
        std::vector<int> orders;
        if (opt.order != 0)
            orders.push_back(opt.order);
        else
            for (int o = 1; o <= BestFeasibleOrder(N); ++o)
                if (size_t(HshTerms(o)) + 2 <= N)  // leave-one-out needs spare lights
                    orders.push_back(o);
        if (orders.empty())
            orders.push_back(1);
        std::vector<double> lambdas = opt.lambda >= 0 ? std::vector<double>{opt.lambda}
                                                      : std::vector<double>{0.0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1};
        double best = 1e300;
        for (int o : orders)
            for (double lam : lambdas) {
                const double e = HshLoocvRmse(dirs, o, lam, sub.data(), want);
                if (e < best * (1.0 - 1e-3)) {  // prefer the simpler model on ties
                    best = e;
                    rep.order = o;
                    rep.lambda = lam;
                }
            }
        rep.loocv_rmse = best * 255.0;
    }

    const int T = HshTerms(rep.order);
    const Eigen::MatrixXd A = BasisMatrix(dirs, rep.order);
    const Eigen::MatrixXf Pf = Projection(A, rep.order, rep.lambda).cast<float>();
    const Eigen::MatrixXf Af = A.cast<float>();

    RexrHeader hdr;
    hdr.width = W;
    hdr.height = H;
    hdr.order = rep.order;
    hdr.light_directions = dirs;
    Vec3 mean;
    double cone = 0;
    for (const Vec3& d : dirs) {
        mean += d;
        cone = std::max(cone, ZenithDeg(d));
    }
    hdr.default_light = Normalize(mean);
    hdr.sampled_cone_deg = cone;
    hdr.blend_width_deg = opt.blend_width_deg;
    hdr.regularization = rep.lambda;
    hdr.float_coefficients = opt.float_coefficients;
    hdr.color_space = "lin_rec709";
    RexrWriter writer(out, hdr, opt.force);
    std::vector<double> bdef(static_cast<size_t>(T));
    HshBasis(rep.order, hdr.default_light, bdef.data());

    std::atomic<double> sq_sum{0.0};
    RexrBand band;
    for (int y0 = 0; y0 < H; y0 += band_rows) {
        const int rows = std::min(band_rows, H - y0);
        if (y0 > 0)
            read_band(y0, rows);
        const size_t px = size_t(W) * rows, cols = px * 3;
        band.Resize(y0, rows, W, T);
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> M(
            samples.data(), Eigen::Index(N), Eigen::Index(cols));
        ParallelFor(0, rows, [&](int64_t r) {
            const Eigen::Index c0 = Eigen::Index(r) * W * 3, nc = Eigen::Index(W) * 3;
            const Eigen::MatrixXf C = Pf * M.middleCols(c0, nc);         // T × (W·3)
            const Eigen::MatrixXf R = Af * C - M.middleCols(c0, nc);     // residuals
            double local = R.squaredNorm();
            std::vector<float> rgb(N * 3);
            for (int x = 0; x < W; ++x) {
                const size_t p = size_t(r) * W + x;
                for (int c = 0; c < 3; ++c) {
                    double pv = 0.0;
                    for (int k = 0; k < T; ++k) {
                        const float v = C(k, x * 3 + c);
                        band.coeff[(size_t(k) * 3 + c) * px + p] = v;
                        pv += bdef[size_t(k)] * v;
                    }
                    band.preview[size_t(c) * px + p] = float(pv);
                }
                for (size_t i = 0; i < N; ++i)
                    for (int c = 0; c < 3; ++c)
                        rgb[i * 3 + c] = M(Eigen::Index(i), c0 + x * 3 + c);
                const LambertPixel lp = PhotometricStereo(dirs, rgb.data());
                band.normal[0 * px + p] = float(lp.normal.x);
                band.normal[1 * px + p] = float(lp.normal.y);
                band.normal[2 * px + p] = float(lp.normal.z);
                for (int c = 0; c < 3; ++c)
                    band.albedo[size_t(c) * px + p] = lp.albedo[c];
            }
            double cur = sq_sum.load();
            while (!sq_sum.compare_exchange_weak(cur, cur + local)) {
            }
        });
        writer.WriteBand(band);
        done_rows += size_t(rows);
        if (progress)
            progress(done_rows, total_work);
    }
    rep.rmse = 255.0 * std::sqrt(sq_sum.load() / (double(N) * W * H * 3));
    writer.SetFitRmse(rep.rmse);
    writer.Finish();
    return rep;
}

}  // namespace screenlit
