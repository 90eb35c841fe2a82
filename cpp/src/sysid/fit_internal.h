#pragma once
// Internal interface between the rigid fit (fit.cc) and the structured fit
// (structured_fit.cc): the record layout, the rigid solution a structured
// fit starts from, and the residual-spectrum stage both run.
#include <array>
#include <cmath>
#include <cstddef>
#include <random>
#include <string>
#include <vector>

#include <ceres/iteration_callback.h>
#include <ceres/solver.h>

#include "hapticrig/sysid/fit.h"

namespace hapticrig::sysid::detail {

// Record geometry shared by FitRecord and EvaluateOnRecord.
struct Layout {
  double period_s = 0.0;
  double unit_m = 0.0;         // residual unit: Δ or unquantized_scale_m
  int length = 0;              // samples per segment
  int first = 0;               // first fitted sample
  int num_segments = 0;
  int max_delay_samples = 0;   // floor of the largest τ the fit may use
  double saturation_fraction = 0.0;
};

Layout CheckAndLayout(const IdentificationRecord& r, const FitOptions& o,
                      std::vector<std::string>* warnings);

// The rigid fit with its internal state: θ = (m, b, c), τ [samples], ε and
// the segment states (x0, v0) per segment.
struct RigidSolution {
  Layout layout;
  double theta[3] = {0.0, 0.0, 0.0};
  double tau = 0.0;
  double eps = 0.0;
  std::vector<double> states;
  FitResult result;
};
RigidSolution FitRigid(const IdentificationRecord& record, const FitOptions& o);

// Stage 7: residual spectrum and its peaks into out->residual_spectrum, with
// warnings into out->summary.warnings.
void AnalyseResidualSpectrum(const IdentificationRecord& record, const Layout& layout,
                             const std::vector<double>& predicted, const FitOptions& o,
                             FitResult* out);

std::string Percent(double x);

// Sample standard deviation (N - 1) of each column of the bootstrap draws
// (at least two draws).
template <std::size_t N>
std::array<double, N> ColumnStd(const std::vector<std::array<double, N>>& draws) {
  std::array<double, N> sd{};
  for (std::size_t i = 0; i < N; ++i) {
    double mean = 0.0;
    for (const auto& d : draws) mean += d[i];
    mean /= draws.size();
    double var = 0.0;
    for (const auto& d : draws) var += (d[i] - mean) * (d[i] - mean);
    sd[i] = std::sqrt(var / (draws.size() - 1));
  }
  return sd;
}

// One segment-bootstrap resample: num_segments draws with replacement from
// rng; the segments drawn (idx, ascending) and how often each was (mult).
void ResampleSegments(int num_segments, std::mt19937_64* rng, std::vector<int>* idx,
                      std::vector<int>* mult);

// Ends a Ceres solve (SOLVER_ABORT) when options.interrupt_requested says
// so; after the solve, ThrowIfAborted turns that into FitInterrupted (the
// hook is not asked again: a signal check consumes the signal).
class InterruptCallback : public ceres::IterationCallback {
 public:
  explicit InterruptCallback(const FitOptions& o) : options_(o) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override;
  // Adds this callback to `so` if the options have an interrupt hook.
  void Install(ceres::Solver::Options* so);
  void ThrowIfAborted() const;

 private:
  const FitOptions& options_;
  bool aborted_ = false;
};

// The structured fit (structured_fit.cc); FitRecord dispatches to it.
FitResult FitStructured(const IdentificationRecord& record, const FitOptions& o);
PredictionResult EvaluateStructured(const IdentificationRecord& record,
                                    const PhysicalParameters& parameters,
                                    const ElementParameters& elements, const FitOptions& o);

}  // namespace hapticrig::sysid::detail
