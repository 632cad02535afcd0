// SPDX-License-Identifier: GPL-3.0-or-later
// Heap allocations of the per-request solves: none after the first call with a workspace.
//
// This file is its own test executable (facesketch_alloc_tests, native/tests/CMakeLists.txt)
// because it counts every allocation of the process: the malloc family through the linker's
// --wrap (each malloc/calloc/realloc/posix_memalign/aligned_alloc call in this binary and in the
// static facesketch_core, which is where Eigen's allocations are compiled in) and a replaced global
// operator new/delete (std::vector, std::string, and libstdc++'s own containers), which allocates
// through the wrapped malloc.
#include <gtest/gtest.h>

// The replacement operator delete frees what the replacement operator new got from malloc.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <new>
#include <thread>
#include <vector>

#include "facesketch/landmarks/landmark_estimator.h"
#include "facesketch/model/build_statistical_model.h"
#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/prior/eigen_surfaces.h"
#include "facesketch/prior/pca.h"
#include "facesketch/surface/surface_solver.h"
#include "test_support.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

extern "C" {
void* __real_malloc(size_t size);
void* __real_calloc(size_t count, size_t size);
void* __real_realloc(void* p, size_t size);
int __real_posix_memalign(void** p, size_t alignment, size_t size);
void* __real_aligned_alloc(size_t alignment, size_t size);
void* __wrap_malloc(size_t size) {
  ++g_allocations;
  return __real_malloc(size);
}
void* __wrap_calloc(size_t count, size_t size) {
  ++g_allocations;
  return __real_calloc(count, size);
}
void* __wrap_realloc(void* p, size_t size) {
  ++g_allocations;
  return __real_realloc(p, size);
}
int __wrap_posix_memalign(void** p, size_t alignment, size_t size) {
  ++g_allocations;
  return __real_posix_memalign(p, alignment, size);
}
void* __wrap_aligned_alloc(size_t alignment, size_t size) {
  ++g_allocations;
  return __real_aligned_alloc(alignment, size);
}
}

// Global operator new/delete through (the wrapped) malloc and free.
void* operator new(std::size_t size) {
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return std::malloc(size ? size : 1);
}
void* operator new(std::size_t size, std::align_val_t align) {
  void* p = nullptr;
  const std::size_t a = std::max(static_cast<std::size_t>(align), sizeof(void*));
  if (posix_memalign(&p, a, size ? size : 1) != 0) throw std::bad_alloc();
  return p;
}
void* operator new[](std::size_t size, std::align_val_t align) { return operator new(size, align); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

using namespace facesketch;

namespace {

// Heap allocations made by f().
template <class F>
long allocations(F&& f) {
  const long before = g_allocations.load();
  f();
  return g_allocations.load() - before;
}

template <class A, class B>
bool same_bits(const Eigen::DenseBase<A>& a, const Eigen::DenseBase<B>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (Eigen::Index j = 0; j < a.cols(); ++j)
    for (Eigen::Index i = 0; i < a.rows(); ++i) {
      const double x = a(i, j), y = b(i, j);
      if (std::memcmp(&x, &y, sizeof(double)) != 0) return false;
    }
  return true;
}

bool same_result(const SurfaceResult& a, const SurfaceResult& b) {
  return same_bits(a.vertices, b.vertices) && same_bits(a.coefficients, b.coefficients) &&
         a.energy == b.energy && a.iterations == b.iterations && a.converged == b.converged &&
         a.landmark_rms_mm == b.landmark_rms_mm;
}

bool same_estimate(const LandmarkEstimate& a, const LandmarkEstimate& b) {
  return same_bits(a.landmarks, b.landmarks) && same_bits(a.coefficients, b.coefficients) &&
         same_bits(a.camera_centre, b.camera_centre) && a.parallel_scale == b.parallel_scale &&
         a.sigma2 == b.sigma2 && a.reprojection_rms_px == b.reprojection_rms_px &&
         a.iterations == b.iterations && a.converged == b.converged && a.energy == b.energy;
}

// A small face-like model (as test_surface_solver.cpp): 30 subjects on a 12 by 12 grid.
struct SurfaceFixture {
  StatisticalModel model;
  std::vector<MatrixXdR> subjects;
  MatrixXdR cartoon;  // gradients of an exaggerated subject relative to the mean
};

const SurfaceFixture& surface_fixture() {
  static const SurfaceFixture f = [] {
    SurfaceFixture fx;
    TrainingSet data;
    MatrixXdR v;
    MatrixXiR t;
    test::grid_mesh(12, v, t);
    v *= 10.0;
    const int n = 30;
    const MatrixXdR c = test::random_matrix(n, 4, 99, 1.0);
    data.triangles = t;
    data.uv = v.leftCols(2);
    data.vertices.resize(n, 3 * v.rows());
    for (int i = 0; i < n; ++i) {
      MatrixXdR s(v.rows(), 3);
      for (int k = 0; k < v.rows(); ++k) {
        const double x = v(k, 0), y = v(k, 1);
        const double bend = 0.004 * c(i, 0) * x;
        s.row(k) << x * std::cos(bend) * (1 + 0.05 * c(i, 1)), y * (1 + 0.05 * c(i, 2)),
            v(k, 2) * (1 + 0.2 * c(i, 3)) + x * std::sin(bend);
      }
      fx.subjects.push_back(s);
      data.vertices.row(i) = Eigen::Map<const Eigen::RowVectorXd>(s.data(), s.size());
    }
    for (int r : {0, 4, 7, 11})
      for (int q : {0, 4, 7, 11}) data.landmark_vertices.push_back(12 * r + q);
    for (size_t l = 0; l < data.landmark_vertices.size(); ++l)
      data.landmark_names.push_back("l" + std::to_string(l));
    data.gender.assign(n, 0);
    data.ethnicity.assign(n, 0);
    data.age = Eigen::VectorXd::Constant(n, 30);
    data.tones = test::random_matrix(n, 3, 5, 0.05);
    data.tones.array() += 0.5;
    BuildOptions o;
    o.deformation_variance = 0.999;
    fx.model = build_statistical_model(data, o);
    const MatrixXdR toon =
        fx.model.mean_vertices + 2.0 * (fx.subjects[12] - fx.model.mean_vertices);
    fx.cartoon = deformation_gradients(fx.model.mean_vertices, toon, fx.model.triangles);
    return fx;
  }();
  return f;
}

MatrixXdR targets_of(const SurfaceFixture& f, int subject, std::uint64_t noise_seed) {
  MatrixXdR t(f.model.landmark_vertices.size(), 3);
  for (size_t i = 0; i < f.model.landmark_vertices.size(); ++i)
    t.row(static_cast<Eigen::Index>(i)) = f.subjects[subject].row(f.model.landmark_vertices[i]);
  return t + test::random_matrix(static_cast<int>(t.rows()), 3, noise_seed, 0.3);
}

// 30 landmarks on a face-like bump in 3 smooth modes (as test_landmark_estimator.cpp).
MatrixXdR landmark_samples(int n, int nl = 30) {
  MatrixXdR base(nl, 3);
  for (int i = 0; i < nl; ++i) {
    const double a = 2.0 * M_PI * i / nl, r = 40.0 + 15.0 * (i % 3);
    base.row(i) << r * std::cos(a), 1.2 * r * std::sin(a), 60.0 * std::exp(-r * r / 3000.0);
  }
  const MatrixXdR c = test::random_matrix(n, 3, 7, 1.0);
  MatrixXdR out(n, 3 * nl);
  for (int s = 0; s < n; ++s)
    for (int i = 0; i < nl; ++i) {
      const double x = base(i, 0), y = base(i, 1), z = base(i, 2);
      out(s, 3 * i) = x * (1 + 0.05 * c(s, 0));
      out(s, 3 * i + 1) = y + 3.0 * c(s, 1) * std::cos(x / 30.0);
      out(s, 3 * i + 2) = z * (1 + 0.1 * c(s, 2));
    }
  return out;
}

struct LandmarkFixture {
  Pca pca;
  MatrixXdR samples;
};

const LandmarkFixture& landmark_fixture() {
  static const LandmarkFixture f = [] {
    LandmarkFixture fx;
    fx.samples = landmark_samples(40);
    fx.pca = pca(fx.samples, {0.99, -1});
    return fx;
  }();
  return f;
}

Camera camera(Projection p) {
  Camera cam;
  cam.projection = p;
  cam.focal_length_px = 2500.0;
  cam.principal_point = Eigen::Vector2d(512, 512);
  cam.width = cam.height = 1024;
  return cam;
}

// Sketch points of sample `s` seen from 500 mm (perspective) or at 3 px/mm (parallel), noisy.
MatrixXdR sketch_points(const LandmarkFixture& f, int s, const Camera& cam, std::uint64_t seed) {
  const Eigen::RowVectorXd r = f.samples.row(s);
  const MatrixXdR x = Eigen::Map<const MatrixXdR>(r.data(), f.samples.cols() / 3, 3);
  const MatrixXdR uv = LandmarkEstimator::project(x, cam, Eigen::Vector3d(3.0, -5.0, 500.0), 3.0);
  return uv + test::random_matrix(static_cast<int>(uv.rows()), 2, seed, 1.5);
}

}  // namespace

TEST(AllocationCounter, SeesEigenStdAndNewAllocations) {
  EXPECT_GE(allocations([] {
              Eigen::VectorXd v(1000);
              v.setZero();
              EXPECT_EQ(v.sum(), 0.0);
            }),
            1);
  EXPECT_GE(allocations([] {
              std::vector<int> v(100, 1);
              EXPECT_EQ(v[99], 1);
            }),
            1);
  EXPECT_GE(allocations([] {
              static double* volatile sink;  // a new the compiler may not elide
              sink = new double(1.0);
              delete sink;
            }),
            1);
  EXPECT_GE(allocations([] {
              const Eigen::MatrixXd a = Eigen::MatrixXd::Identity(40, 40);
              const Eigen::MatrixXd b = a * a;  // a product's temporary
              EXPECT_EQ(b(0, 0), 1.0);
            }),
            1);
  EXPECT_EQ(allocations([] {}), 0);
}

TEST(SolverAllocations, SurfaceSolveAllocatesNothingAfterTheFirstCall) {
  const SurfaceFixture& f = surface_fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  const MatrixXdR t1 = targets_of(f, 4, 8), t2 = targets_of(f, 9, 3), t3 = targets_of(f, 21, 5);
  SurfaceSolver::Workspace ws;
  SurfaceResult r;
  solver.solve(ex, t1, ws, r);  // warm-up: sizes the workspace and the result
  ASSERT_GE(r.iterations, 2);   // a real Gauss–Newton solve, with steps to accept or reject
  EXPECT_EQ(allocations([&] { solver.solve(ex, t2, ws, r); }), 0);
  EXPECT_EQ(allocations([&] { solver.solve(ex, t3, ws, r); }), 0);
  EXPECT_EQ(allocations([&] { solver.solve(ex, t1, ws, r); }), 0);
  // The same bits as the call without a workspace.
  EXPECT_TRUE(same_result(r, solver.solve(ex, t1)));
}

TEST(SolverAllocations, BlendAndLinearSolvesAllocateNothingAfterTheFirstCall) {
  const SurfaceFixture& f = surface_fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  const MatrixXdR t1 = targets_of(f, 3, 1), t2 = targets_of(f, 17, 2);
  SurfaceSolver::Workspace ws;
  SurfaceResult r;
  solver.solve_blend(ex, f.cartoon, 0.4, t1, ws, r);
  EXPECT_EQ(allocations([&] { solver.solve_blend(ex, f.cartoon, 0.7, t2, ws, r); }), 0);
  EXPECT_EQ(allocations([&] { solver.solve(ex, t2, ws, r); }), 0);  // one workspace for both
  EXPECT_EQ(allocations([&] { solver.solve_blend(ex, f.cartoon, 0.4, t1, ws, r); }), 0);
  EXPECT_TRUE(same_result(r, solver.solve_blend(ex, f.cartoon, 0.4, t1)));

  MatrixXdR x;
  solver.solve_gradients(f.cartoon, t1, x);
  EXPECT_EQ(allocations([&] { solver.solve_gradients(f.cartoon, t2, x); }), 0);
  EXPECT_TRUE(same_bits(x, solver.solve_gradients(f.cartoon, t2)));

  const DeformationGradientSolver& dgs = solver.gradient_solver();
  MatrixXdR e;
  dgs.gradient_residual(x, f.cartoon, e);
  EXPECT_EQ(allocations([&] {
              dgs.solve(f.cartoon, t1, x);
              dgs.gradient_residual(x, f.cartoon, e);
            }),
            0);
  EXPECT_TRUE(same_bits(e, MatrixXdR(dgs.apply_gradient(x) - f.cartoon)));
}

TEST(SolverAllocations, TheDirectSolvePathGivesEigensBits) {
  // The allocation-free vertex solve and T x repeat the operations of the Eigen expressions
  // they replace; a change of Eigen's factor layout or kernels would show here.
  const SurfaceFixture& f = surface_fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const DeformationGradientSolver& dgs = solver.gradient_solver();
  const MatrixXdR t = targets_of(f, 6, 9);
  Eigen::MatrixXd rhs = dgs.gradient_rhs(f.cartoon);
  for (size_t i = 0; i < dgs.constrained().size(); ++i)
    rhs.row(dgs.constrained()[i]) += dgs.constraint_weight() * t.row(static_cast<Eigen::Index>(i));
  MatrixXdR x;
  dgs.solve(f.cartoon, t, x);
  EXPECT_TRUE(same_bits(x, dgs.solve_normal(rhs)));

  const Eigen::MatrixXd tx = dgs.gradient_operator() * Eigen::MatrixXd(x);  // row 3j+c, col r
  MatrixXdR expected(dgs.num_triangles(), 9);
  for (Eigen::Index j = 0; j < expected.rows(); ++j)
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < 3; ++r) expected(j, 3 * r + c) = tx(3 * j + c, r);
  EXPECT_TRUE(same_bits(dgs.apply_gradient(x), expected));
  MatrixXdR e;
  dgs.gradient_residual(x, f.cartoon, e);
  EXPECT_TRUE(same_bits(e, MatrixXdR(expected - f.cartoon)));
}

TEST(SolverAllocations, SurfaceCallsWithoutAWorkspaceAllocateOnlyTheirResult) {
  const SurfaceFixture& f = surface_fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  const MatrixXdR t1 = targets_of(f, 4, 8), t2 = targets_of(f, 9, 3);
  solver.solve(ex, t1);
  solver.solve_blend(ex, f.cartoon, 0.5, t1);
  // vertices, coefficients, energies: the internal workspace is reused.
  EXPECT_LE(allocations([&] { solver.solve(ex, t2); }), 3);
  EXPECT_LE(allocations([&] { solver.solve_blend(ex, f.cartoon, 0.5, t2); }), 3);
  EXPECT_LE(allocations([&] { solver.solve_gradients(f.cartoon, t2); }), 1);
}

TEST(SolverAllocations, LandmarkEstimateAllocatesNothingAfterTheFirstCall) {
  const LandmarkFixture& f = landmark_fixture();
  const LandmarkEstimator est(f.pca);
  const int nl = est.num_landmarks();
  std::vector<bool> some(nl, true);
  for (int i : {2, 11, 17, 25}) some[i] = false;
  for (const Projection p : {Projection::Perspective, Projection::Parallel}) {
    const Camera cam = camera(p);
    const MatrixXdR a = sketch_points(f, 3, cam, 11), b = sketch_points(f, 27, cam, 12);
    LandmarkEstimatorOptions o;
    o.prior_mean = f.samples.row(5).transpose();
    LandmarkEstimator::Workspace ws;
    LandmarkEstimate r;
    est.estimate(a, some, cam, o, ws, r);  // warm-up
    ASSERT_GE(r.iterations, 3);
    EXPECT_EQ(allocations([&] { est.estimate(b, some, cam, o, ws, r); }), 0);
    EXPECT_EQ(allocations([&] { est.estimate(a, some, cam, o, ws, r); }), 0);
    EXPECT_TRUE(same_estimate(r, est.estimate(a, some, cam, o)));
    // All placed: new sizes once, then nothing again.
    const std::vector<bool> all(nl, true);
    est.estimate(a, all, cam, {}, ws, r);
    EXPECT_EQ(allocations([&] { est.estimate(b, all, cam, {}, ws, r); }), 0);
    EXPECT_TRUE(same_estimate(r, est.estimate(b, all, cam)));
  }
}

TEST(SolverAllocations, EstimateWithoutAWorkspaceAllocatesOnlyItsResult) {
  const LandmarkFixture& f = landmark_fixture();
  const LandmarkEstimator est(f.pca);
  const std::vector<bool> all(est.num_landmarks(), true);
  for (const Projection p : {Projection::Perspective, Projection::Parallel}) {
    const Camera cam = camera(p);
    const MatrixXdR a = sketch_points(f, 3, cam, 11), b = sketch_points(f, 27, cam, 12);
    est.estimate(a, all, cam);
    // landmarks, coefficients, energies
    EXPECT_LE(allocations([&] { est.estimate(b, all, cam); }), 3);
  }
}

TEST(SolverAllocations, ConcurrentCallsWithoutAWorkspaceGiveTheSerialResults) {
  const SurfaceFixture& f = surface_fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  const LandmarkFixture& lf = landmark_fixture();
  const LandmarkEstimator est(lf.pca);
  const Camera cam = camera(Projection::Perspective);
  const std::vector<bool> all(est.num_landmarks(), true);
  constexpr int kThreads = 4, kRounds = 6;
  std::vector<MatrixXdR> targets, points;
  std::vector<SurfaceResult> serial;
  std::vector<LandmarkEstimate> serial_est;
  for (int i = 0; i < kThreads; ++i) {
    targets.push_back(targets_of(f, 2 + 5 * i, 40 + i));
    points.push_back(sketch_points(lf, 4 + 7 * i, cam, 50 + i));
    serial.push_back(solver.solve(ex, targets.back()));
    serial_est.push_back(est.estimate(points.back(), all, cam));
  }
  std::vector<int> mismatches(kThreads, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < kThreads; ++i)
    threads.emplace_back([&, i] {
      for (int round = 0; round < kRounds; ++round) {
        if (!same_result(solver.solve(ex, targets[i]), serial[i])) ++mismatches[i];
        if (!same_estimate(est.estimate(points[i], all, cam), serial_est[i])) ++mismatches[i];
      }
    });
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kThreads; ++i) EXPECT_EQ(mismatches[i], 0) << "thread " << i;
}
