// SPDX-License-Identifier: MIT
// screenlit (private) — the HSH least-squares machinery shared by the model choice, the
// compact basis and the band fit (Eigen, so kept out of the public headers).
#pragma once

#include <Eigen/Dense>

#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

/// A: N×T, the HSH basis (RTI convention) at each direction.
Eigen::MatrixXd BasisMatrix(const std::vector<Vec3>& dirs, int order);

/// The penalty W = s·(λ·R + μ·I): R = diag((l(l+1))²)/(n(n+1))² penalises high orders, μ pulls
/// every coefficient towards the prior; s = tr(AᵀA)/T makes both scale-free.
Eigen::MatrixXd Penalty(const Eigen::MatrixXd& AtA, int order, double lambda, double mu);

/// P = (AᵀA + W)⁻¹Aᵀ and, optionally, the prior gain Q = (AᵀA + W)⁻¹W: the regularised fit is
/// c = P·y + Q·c_prior.
Eigen::MatrixXd Projection(const Eigen::MatrixXd& A, int order, double lambda, double mu = 0.0,
                           Eigen::MatrixXd* prior_gain = nullptr);

/// G (T×3): the HSH coefficients of the linear lobe l ↦ n·l over the hemisphere, so that a
/// Lambertian pixel ρ·(n·l) has coefficients ρ·G·n.
Eigen::MatrixXd LambertLobe(int order);

/// The T×N projection P = (AᵀA + λ·s·R)⁻¹Aᵀ (row-major) for lights `dirs`, where A is
/// the N×T HSH basis matrix, R = diag((l(l+1))²)/(n(n+1))² penalises high orders and
/// s = tr(AᵀA)/T makes λ scale-free. Plain least squares for λ = 0.
std::vector<double> HshProjection(const std::vector<Vec3>& dirs, int order, double lambda);

/// Leave-one-out RMSE (same units as `samples`) of an HSH fit of (order, λ, μ), over the
/// columns of `samples` (N rows, `cols` columns, row-major), in closed form. With
/// `prior` (T rows × `cols`, row-major) the penalty pulls towards those coefficients.
double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                    double mu = 0.0, const float* prior = nullptr);

/// The samples' Gram matrix Σ_cols y·yᵀ (N×N), y a column of `samples` (N rows × cols, row-major)
/// less A·prior when `prior` is given: all that the leave-one-out and edge errors need of the
/// columns. One O(N²·cols) pass, then each (λ, μ) costs O(N³) (the model choice tries 210 on
/// 6000 columns: 1.85 s → 0.1 s at 41 lights).
Eigen::MatrixXd SampleGram(const std::vector<Vec3>& dirs, int order, const float* samples, size_t cols,
                           const float* prior);
/// HshLoocvRmse and EdgeHoldoutRmse (below) of columns given by their SampleGram.
double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, double mu, const Eigen::MatrixXd& gram,
                    size_t cols);
double EdgeHoldoutRmse(const std::vector<Vec3>& dirs, int order, double lambda, double mu, const Eigen::MatrixXd& gram,
                       size_t cols);

/// The highest order whose (n+1)² terms fit in n lights.
int BestFeasibleOrder(size_t n);

/// Extrapolation error of an (order, λ, μ) fit: fitted to the inner ¾ of the lights (by angle
/// from their mean direction), predicting the outer ¼. Same units as `samples` (N rows × cols,
/// row-major; `prior` T rows × cols or null). With fewer inner lights than terms, λ ≥ 10⁻³
/// (the fit determined by the penalty); < 0 with fewer than 5 inner lights.
double EdgeHoldoutRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                       double mu, const float* prior);

}  // namespace screenlit
