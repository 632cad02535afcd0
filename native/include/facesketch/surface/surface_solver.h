// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "facesketch/prior/eigen_surfaces.h"
#include "facesketch/shared_workspace.h"
#include "facesketch/surface/deformation_gradient_solver.h"
#include "facesketch/types.h"

namespace facesketch {

struct SurfaceSolverOptions {
  /// Landmark constraint weight w of ‖T x − A‖²_M + w·ā·‖C x − S‖² (ā = mean triangle area, so
  /// w = 1 weighs a landmark like one average triangle's gradient).
  double constraint_weight = 20.0;
  /// Gaussian prior μ‖c‖² on the example coefficients (c in standard deviations, μ relative to
  /// the total rest area): keeps a sparse landmark set from over-fitting the eigen-surfaces.
  double prior_weight = 1e-4;
  int max_iterations = 12;
  double tolerance = 1e-4;  ///< relative energy decrease that ends the Gauss–Newton iterations
};

/// Result of a MeshIK solve.
struct SurfaceResult {
  MatrixXdR vertices;            ///< #V by 3, mm
  Eigen::VectorXd coefficients;  ///< #K example weights c (eigen-surface i gets weight c_i)
  int iterations = 0;
  bool converged = false;
  std::vector<double> energy;    ///< energy before the first and after every accepted step
  double landmark_rms_mm = 0.0;  ///< RMS distance of the constrained vertices to their targets
};

/// An example set laid out for one SurfaceSolver: the base features, each example's difference
/// from them (a column per example) and the reduced Gauss–Newton matrix at the base (c = 0).
/// Made by SurfaceSolver::prepare once per gender × ethnicity group and reused for every solve.
struct MeshIkExamples {
  Eigen::VectorXd log_rotation0;   ///< 3·#F
  Eigen::VectorXd stretch0;        ///< 6·#F
  Eigen::MatrixXd d_log_rotation;  ///< 3·#F by #K
  Eigen::MatrixXd d_stretch;       ///< 6·#F by #K
  Eigen::MatrixXd gauss_newton;  ///< #K by #K: JᵀMJ − JᵀMT N⁻¹ TᵀMJ at c = 0 (no prior, β = 0)
  int count() const { return static_cast<int>(d_log_rotation.cols()); }
};

/// MeshIK surface synthesis (paper section 6.1, Eq. 4; Sumner et al. 2005), prefactored.
///
/// The examples are feature vectors (log R, S per triangle, relative to the rest mesh: the
/// eigen-surfaces EigenSurface_i = μ_DG + α_DG(i)). The blended features are
/// log R(c) = log R₀ + Σ c_i (log R_i − log R₀) and S(c) likewise, with log R and S interpolated
/// separately; each triangle's target is A_j(c) = exp(log R_j(c))·S_j(c), restricted to the
/// triangle's plane. MeshIK finds
///   argmin_{x,c} ‖T x − A(c)‖²_M + w‖C x − S‖² + μ‖c‖²
/// by Gauss–Newton on c with x eliminated: x*(c) is one prefactored sparse solve, the gradient in
/// c is exact (computed by the adjoint, two products with the example matrices), and the reduced
/// Gauss–Newton matrix JᵀMJ − JᵀMT N⁻¹ TᵀMJ + μI (N = TᵀMT + wCᵀC) is the one at the start
/// point c = 0, computed once per example set in prepare() — exact for the first step, a
/// simplified (chord) Gauss–Newton after it, since faces stay close to the mean. Levenberg damping
/// with step acceptance makes the energy decrease monotonically.
///
/// Eq. 5 (cartoon blending, section 6.2) uses the same machinery: targets
/// (1 − β)·A_h(c) + β·A_c for a fixed cartoon gradient field A_c.
///
/// Prefactor once, re-solve without allocating (the libigl/eos pattern): everything a solve
/// needs that depends only on the mesh is built by the constructor, per example set by prepare(),
/// and the per-solve memory lives in a Workspace. The calls that take a Workspace and a result
/// allocate nothing once both have been through one solve of the same sizes (#F, #V, #K; a
/// Gauss–Newton result keeps max_iterations + 1 energies of capacity). Thread safety: the solver
/// itself is immutable after construction; a Workspace (and a result) must be used by one call at
/// a time, so give each thread its own. The calls without one use the solver's internal
/// workspace when it is free, a private one otherwise (see SharedWorkspace): they are safe to call
/// concurrently, and allocate only their result (vertices, coefficients, energies) when
/// uncontended. Results are bit-identical either way.
class SurfaceSolver {
 public:
  /// Per-solve scratch memory (about 0.5 kB per triangle), sized by the first solve that uses it.
  class Workspace {
   public:
    Workspace() = default;

   private:
    friend class SurfaceSolver;
    struct Triangle {                      // per-triangle state at the last evaluated c
      Eigen::Matrix3d rot, rs;             // exp(log R_j(c)) and R·S
      Eigen::Vector3d omega;               // log R_j(c)
      double theta, sin_theta, cos_theta;  // ‖ω‖ and its sine and cosine
    };
    void reserve(int num_triangles, int num_vertices, int count);
    std::vector<Triangle> triangle;
    MatrixXdR a, e;          // targets A(c) and residual T x − A (#F by 9)
    MatrixXdR x, xn;         // current and trial vertices
    Eigen::VectorXd f3, f6;  // blended log R, S (evaluate), their adjoints (descent)
    Eigen::VectorXd c, cn, step, g, g2;
    Eigen::MatrixXd h, hd;  // Gauss–Newton matrix, damped
    Eigen::LDLT<Eigen::MatrixXd> ldlt;
  };

  /// rest: the mean face (#V by 3) the features are relative to; triangles #F by 3; constrained:
  /// the landmark vertices. The normal matrix is factored here, once.
  SurfaceSolver(const Eigen::Ref<const MatrixXdR>& rest,
                const Eigen::Ref<const MatrixXiR>& triangles, const std::vector<int>& constrained,
                const SurfaceSolverOptions& options = {});

  /// MeshIK over an example set (rows 0..K of log_rotation/stretch; row 0 the base) to the
  /// constraint targets (#C by 3). Throws std::invalid_argument on size mismatches or
  /// non-finite targets. Prepares the examples on every call (allocates): for repeated solves
  /// prepare() once.
  SurfaceResult solve(const EigenSurfaces& examples,
                      const Eigen::Ref<const MatrixXdR>& targets) const;
  /// Lay out an example set for this solver (cost: one Jacobian and #K·3 triangular solves).
  MeshIkExamples prepare(const EigenSurfaces& examples) const;
  /// The same with a prepared example set (no per-call setup: the live-update path).
  SurfaceResult solve(const MeshIkExamples& examples,
                      const Eigen::Ref<const MatrixXdR>& targets) const;
  /// The same into `result` with the caller's workspace: no allocation after the first call.
  /// On an exception `result` is left unspecified.
  void solve(const MeshIkExamples& examples, const Eigen::Ref<const MatrixXdR>& targets,
             Workspace& workspace, SurfaceResult& result) const;

  /// Eq. 5: MeshIK whose per-triangle targets are (1 − β)·A(c) + β·cartoon (cartoon: #F by 9
  /// gradients relative to the rest mesh), β in [0, 1].
  SurfaceResult solve_blend(const MeshIkExamples& examples,
                            const Eigen::Ref<const MatrixXdR>& cartoon, double beta,
                            const Eigen::Ref<const MatrixXdR>& targets) const;
  /// The same into `result` with the caller's workspace: no allocation after the first call.
  void solve_blend(const MeshIkExamples& examples, const Eigen::Ref<const MatrixXdR>& cartoon,
                   double beta, const Eigen::Ref<const MatrixXdR>& targets, Workspace& workspace,
                   SurfaceResult& result) const;

  /// The linear case: vertices for fixed gradients (#F by 9) and targets.
  MatrixXdR solve_gradients(const Eigen::Ref<const MatrixXdR>& gradients,
                            const Eigen::Ref<const MatrixXdR>& targets) const;
  /// The same into `vertices` (#V by 3; resized only if needed): no allocation, no workspace.
  void solve_gradients(const Eigen::Ref<const MatrixXdR>& gradients,
                       const Eigen::Ref<const MatrixXdR>& targets, MatrixXdR& vertices) const;

  const DeformationGradientSolver& gradient_solver() const { return solver_; }
  const SurfaceSolverOptions& options() const { return options_; }

 private:
  void check_blend(const Eigen::Ref<const MatrixXdR>& cartoon, double beta) const;
  void run(const MeshIkExamples& examples, const Eigen::Ref<const MatrixXdR>* cartoon, double beta,
           const Eigen::Ref<const MatrixXdR>& targets, Workspace& ws, SurfaceResult& result) const;

  SurfaceSolverOptions options_;
  DeformationGradientSolver solver_;
  std::vector<Eigen::Matrix3d> tangent_;  // per-triangle projector onto the rest triangle's plane
  double total_area_ = 0.0;
  SharedWorkspace<Workspace> workspace_;  // for the calls without a Workspace
};

}  // namespace facesketch
