// SPDX-License-Identifier: MIT
#include "model_choice.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "hsh_fit.h"
#include "screenlit/fit.h"
#include "screenlit/hsh.h"
#include "screenlit/photometric_stereo.h"
#include "screenlit/shape.h"

namespace screenlit {

ModelChoice ChooseModel(const std::vector<Vec3>& dirs, const PixelSamples& sub, int order, double lambda, double mu) {
    const size_t N = dirs.size(), n = sub.n, want = n * 3;
    const bool auto_mu = mu < 0.0;
    ModelChoice ch;
    // Each pixel's Lambertian lobe from photometric stereo under the declared lights: the prior
    // the penalty pulls towards (and the colour the compact basis factors out).
    ch.lambert.resize(n);
    {
        PsWorkspace ws;
        std::vector<float> rgb(N * 3);
        for (size_t j = 0; j < n; ++j) {
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = sub.Pixel(i, j)[c];
            ch.lambert[j] = PhotometricStereo(dirs, rgb.data(), ws);
        }
    }
    std::vector<int> orders;
    if (order != 0)
        orders.push_back(order);
    else
        for (int o = 1; o <= BestFeasibleOrder(N); ++o)
            if (size_t(HshTerms(o)) + 2 <= N)  // leave-one-out needs spare lights
                orders.push_back(o);
    if (orders.empty())
        orders.push_back(1);
    const std::vector<double> lambdas = lambda >= 0 ? std::vector<double>{lambda}
                                                    : std::vector<double>{0.0, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0};
    const std::vector<double> mus = auto_mu ? std::vector<double>{0.0, 0.01, 0.03, 0.1, 0.3, 1.0} : std::vector<double>{mu};
    struct Choice {
        int order = 0;
        double lambda = 0.0, loocv = 1e300, edge = -1.0;
    };
    std::map<double, Choice> per_mu;
    std::vector<float> prior;
    for (int o : orders) {
        if (auto_mu || mu > 0.0) {  // the prior coefficients ρ_c·G·n of every subsample column
            const Eigen::MatrixXd G = LambertLobe(o);
            const int T = HshTerms(o);
            prior.assign(size_t(T) * want, 0.0f);
            for (size_t j = 0; j < n; ++j) {
                const Vec3 nn = ch.lambert[j].normal;
                const Eigen::VectorXd g = G * Eigen::Vector3d(nn.x, nn.y, nn.z);
                for (int k = 0; k < T; ++k)
                    for (int c = 0; c < 3; ++c)
                        prior[size_t(k) * want + j * 3 + c] = float(g(k) * ch.lambert[j].albedo[c]);
            }
        }
        // The columns' Gram matrices, without and with the prior (which μ only weighs): each
        // (λ, μ) below is then an N×N computation, whatever the number of pixels.
        const Eigen::MatrixXd gram = SampleGram(dirs, o, sub.values.data(), want, nullptr);
        const Eigen::MatrixXd gram_prior =
            prior.empty() ? Eigen::MatrixXd() : SampleGram(dirs, o, sub.values.data(), want, prior.data());
        for (double m : mus)
            for (double lam : lambdas) {
                const Eigen::MatrixXd& g = m > 0.0 ? gram_prior : gram;
                const double e = HshLoocvRmse(dirs, o, lam, m, g, want);
                Choice& c = per_mu[m];
                if (e < c.loocv * (1.0 - 1e-3)) {  // prefer the simpler model on ties
                    c = {o, lam, e, 0.0};
                    if (auto_mu)  // what the prior is for: the edge of the sampled region
                        c.edge = EdgeHoldoutRmse(dirs, o, lam, m, g, want);
                }
            }
    }
    // For each μ the (order, λ) of least leave-one-out error; among those, the μ of least
    // combined interpolation (leave-one-out) and edge (extrapolation) error.
    double best = 1e300;
    for (const auto& [m, c] : per_mu) {
        const double score = c.edge >= 0.0 ? std::hypot(c.loocv, c.edge) : c.loocv;
        if (score < best * (1.0 - 1e-3)) {
            best = score;
            ch.order = c.order;
            ch.lambda = c.lambda;
            ch.mu = m;
            ch.loocv = c.loocv;
        }
    }
    return ch;
}

double NoiseFloor(const std::vector<Vec3>& dirs, const PixelSamples& sub, int order) {
    const size_t N = dirs.size(), n = sub.n;
    // Two scales of what a model leaves, each the noise plus an error of its own model, so each an
    // upper bound of the noise; the floor is the lower of their lower quartiles over the pixels.
    // 1. A plain least-squares HSH fit of `order`: √(RSS/(3(N − T))). Highlights and cast shadows
    //    under a dome's wide lights are beyond a low order, and it counts them as noise (the
    //    glossy stone's 0.085, a glossy sphere's 0.023, against the simulated camera's ~0.002).
    double hsh = std::numeric_limits<double>::infinity();
    {
        int o = order;
        while (o > 1 && size_t(HshTerms(o)) + 2 > N)
            --o;
        const size_t T = size_t(HshTerms(o));
        if (n > 0 && N > T) {
            const Eigen::MatrixXd A = BasisMatrix(dirs, o);
            const Eigen::MatrixXd R =
                Eigen::MatrixXd::Identity(Eigen::Index(N), Eigen::Index(N)) - A * Projection(A, o, 0.0);
            std::vector<double> sd(n);
            Eigen::MatrixXd Y(Eigen::Index(N), 3);
            for (size_t j = 0; j < n; ++j) {
                for (size_t i = 0; i < N; ++i)
                    for (int c = 0; c < 3; ++c)
                        Y(Eigen::Index(i), c) = sub.Pixel(i, j)[c];
                sd[j] = std::sqrt((R * Y).squaredNorm() / double(3 * (N - T)));
            }
            std::nth_element(sd.begin(), sd.begin() + long(n / 4), sd.end());
            hsh = sd[n / 4];
        }
    }
    // 2. Each pixel's photometric-stereo fit, by a robust scale: 1.4826 × the median of
    //    |I_c − ρ_c·max(0, n·l)| over its samples and channels, to which a dome's highlights and
    //    cast shadows are outliers. A monitor's lights near the view put a glossy object's lobe
    //    into most samples, and then the median is no longer robust (the monitor-lit relief's
    //    0.027 against 0.0029), where the smooth HSH fits the lobe.
    double lambert = std::numeric_limits<double>::infinity();
    {
        PsWorkspace ws;
        std::vector<float> rgb(N * 3);
        std::vector<double> scale, r(N * 3);
        scale.reserve(n);
        for (size_t j = 0; j < n; ++j) {
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = sub.Pixel(i, j)[c];
            const LambertPixel lp = PhotometricStereo(dirs, rgb.data(), ws);
            if (!lp.ok)
                continue;
            for (size_t i = 0; i < N; ++i) {
                const double shade = std::max(0.0, Dot(lp.normal, dirs[i]));
                for (int c = 0; c < 3; ++c)
                    r[i * 3 + c] = std::fabs(double(rgb[i * 3 + c]) - lp.albedo[c] * shade);
            }
            std::nth_element(r.begin(), r.begin() + long(r.size() / 2), r.end());
            scale.push_back(1.4826 * r[r.size() / 2]);
        }
        if (scale.size() >= 16) {
            std::nth_element(scale.begin(), scale.begin() + long(scale.size() / 4), scale.end());
            lambert = scale[scale.size() / 4];
        }
    }
    const double floor = std::min(hsh, lambert);
    return std::isfinite(floor) ? floor : 0.0;
}

PixelSamples SignalPixels(const std::vector<Vec3>& dirs, const PixelSamples& all, double noise_floor,
                           size_t min_count) {
    const size_t N = dirs.size();
    std::vector<size_t> keep;
    PsWorkspace ws;
    std::vector<float> rgb(N * 3);
    for (size_t j = 0; j < all.n; ++j) {
        for (size_t i = 0; i < N; ++i)
            for (int c = 0; c < 3; ++c)
                rgb[i * 3 + c] = all.Pixel(i, j)[c];
        const LambertPixel lp = PhotometricStereo(dirs, rgb.data(), ws);
        const double rho = (double(lp.albedo[0]) + lp.albedo[1] + lp.albedo[2]) / 3.0;
        // The albedo against the noise floor alone (σ_f of NormalConfidence): a grazing rim, whose
        // normal is uncertain for want of lights, still holds a signal the model must fit.
        if (lp.ok && NormalConfidence(0.0f, rho, noise_floor) >= kMaskConfidence)
            keep.push_back(j);
    }
    if (keep.size() < min_count || keep.size() == all.n)
        return all;
    PixelSamples t;
    t.Resize(all.lights, keep.size());
    for (size_t k = 0; k < keep.size(); ++k) {
        for (size_t i = 0; i < all.lights; ++i)
            for (int c = 0; c < 3; ++c)
                t.values[(i * t.n + k) * 3 + c] = all.Pixel(i, keep[k])[c];
        t.x[k] = all.x[keep[k]];
        t.y[k] = all.y[keep[k]];
    }
    return t;
}

}  // namespace screenlit
