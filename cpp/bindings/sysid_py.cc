// Bindings for cpp/include/hapticrig/sysid/ (the fit: fit.h; a trial's log back to
// its IdentificationRecord: record_from_log.h). The excitation that produces the
// trials is bound by excitation_py.cc.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/sysid/record_from_log.h"
#include "hapticrig/sysid/fit.h"
#include "hapticrig/sysid/select_structure.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

using sysid::FitOptions;
using sysid::FitResult;
using sysid::FitSummary;
using sysid::IdentificationRecord;
using sysid::Objective;
using sysid::PhysicalParameters;
using sysid::PredictionResult;
using sysid::ElementParameters;
using sysid::ModelStructure;
using sysid::ResidualSpectrum;
using sysid::SpectralPeak;

// Runs fit(options) without the GIL, with options.interrupt_requested
// checking the interpreter's pending signals (Ctrl-C, SIGTERM) after every
// Ceres iteration: the handler's exception (KeyboardInterrupt, ...) is then
// raised in place of the fit's result.
template <class Fit>
auto Interruptible(FitOptions options, Fit&& fit) {
  std::shared_ptr<py::error_already_set> pending;
  options.interrupt_requested = [&pending]() {
    if (pending) return true;
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() == 0) return false;
    pending = std::make_shared<py::error_already_set>();
    return true;
  };
  try {
    py::gil_scoped_release release;
    return fit(options);
  } catch (const sysid::FitInterrupted&) {
    if (pending) throw py::error_already_set(*pending);
    throw;
  }
}

py::array_t<double> ToArray(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

std::vector<double> FromArray(const py::array_t<double, py::array::c_style | py::array::forcecast>& a,
                              const char* name) {
  if (a.ndim() != 1) {
    throw std::invalid_argument(std::string(name) + " must be a 1-D array, got " +
                                std::to_string(a.ndim()) + " dimensions");
  }
  return std::vector<double>(a.data(), a.data() + a.size());
}

void InitSysid(py::module_& m) {
  py::class_<PhysicalParameters>(m, "PhysicalParameters",
                                 "m [kg], b [Ns/m], c [N], td [s] of an identified device.")
      .def(py::init([](double m_, double b, double c, double td) {
             return PhysicalParameters{m_, b, c, td};
           }),
           py::kw_only(), py::arg("m"), py::arg("b"), py::arg("c"), py::arg("td") = 0.0)
      .def_readwrite("m", &PhysicalParameters::m_kg, "mass m [kg]")
      .def_readwrite("b", &PhysicalParameters::b_Ns_per_m, "viscous damping b [Ns/m]")
      .def_readwrite("c", &PhysicalParameters::c_N, "Coulomb friction c [N]")
      .def_readwrite("td", &PhysicalParameters::td_s, "delay t_d [s]")
      .def("__repr__", [](const PhysicalParameters& p) {
        return py::str("PhysicalParameters(m={}, b={}, c={}, td={})")
            .format(p.m_kg, p.b_Ns_per_m, p.c_N, p.td_s);
      });

  py::class_<ElementParameters>(m, "ElementParameters", R"doc(
Plant-element parameters of a structured fit (SI; 0 where absent): mode_f_hz
[Hz] (free-free), mode_zeta, mode_mass_ratio (handle / total mass),
amp_bw_hz [Hz], c_static [N] (breakaway friction).)doc")
      .def(py::init([](double f, double z, double r, double bw, double cs) {
             return ElementParameters{f, z, r, bw, cs};
           }),
           py::kw_only(), py::arg("mode_f_hz") = 0.0, py::arg("mode_zeta") = 0.0,
           py::arg("mode_mass_ratio") = 0.0, py::arg("amp_bw_hz") = 0.0,
           py::arg("c_static") = 0.0)
      .def_readwrite("mode_f_hz", &ElementParameters::mode_f_hz, "mode frequency [Hz]")
      .def_readwrite("mode_zeta", &ElementParameters::mode_zeta, "mode damping ratio")
      .def_readwrite("mode_mass_ratio", &ElementParameters::mode_mass_ratio,
                     "handle mass / total mass")
      .def_readwrite("amp_bw_hz", &ElementParameters::amp_bw_hz, "amplifier bandwidth [Hz]")
      .def_readwrite("c_static", &ElementParameters::c_static_N, "breakaway friction [N]")
      .def("__repr__", [](const ElementParameters& e) {
        return py::str("ElementParameters(mode_f_hz={}, mode_zeta={}, mode_mass_ratio={}, "
                       "amp_bw_hz={}, c_static={})")
            .format(e.mode_f_hz, e.mode_zeta, e.mode_mass_ratio, e.amp_bw_hz, e.c_static_N);
      });

  py::class_<SpectralPeak>(m, "SpectralPeak", "A flagged residual-spectrum peak.")
      .def_readonly("frequency_hz", &SpectralPeak::frequency_hz, "[Hz]")
      .def_readonly("ratio", &SpectralPeak::ratio, "PSD over its local median")
      .def_readonly("in_excited_band", &SpectralPeak::in_excited_band);

  py::class_<ResidualSpectrum>(m, "ResidualSpectrum", R"doc(
Welch spectrum of a fit's residual [counts^2/Hz] over frequency_hz [Hz], the
flagged peaks, and the excited band [excited_low_hz, excited_high_hz] of the
record's force.)doc")
      .def_property_readonly("frequency_hz",
                             [](const ResidualSpectrum& s) { return ToArray(s.frequency_hz); })
      .def_property_readonly("psd", [](const ResidualSpectrum& s) { return ToArray(s.psd_counts2_per_hz); },
                             "[counts^2/Hz]")
      .def_readonly("peaks", &ResidualSpectrum::peaks)
      .def_readonly("excited_low_hz", &ResidualSpectrum::excited_low_hz)
      .def_readonly("excited_high_hz", &ResidualSpectrum::excited_high_hz);

  py::class_<IdentificationRecord>(m, "IdentificationRecord", R"doc(
One excitation trial: per sample k, time t_k [s], quantized position y_k [m]
and the commanded force F_k [N] written after reading y_k (held to t_{k+1});
delta [m] is the encoder step (0: unquantized), period [s] the sample period
(0: from time), max_force [N] the actuator limit (0: unknown).)doc")
      .def(py::init([](py::array_t<double, py::array::c_style | py::array::forcecast> time,
                       py::array_t<double, py::array::c_style | py::array::forcecast> position,
                       py::array_t<double, py::array::c_style | py::array::forcecast> force,
                       double delta, double period, double max_force, std::string description) {
             IdentificationRecord r;
             r.time_s = FromArray(time, "time");
             r.position_m = FromArray(position, "position");
             r.force_N = FromArray(force, "force");
             r.delta_m = delta;
             r.period_s = period;
             r.max_force_N = max_force;
             r.description = std::move(description);
             return r;
           }),
           py::arg("time"), py::arg("position"), py::arg("force"), py::kw_only(),
           py::arg("delta"), py::arg("period") = 0.0, py::arg("max_force") = 0.0,
           py::arg("description") = "")
      .def_property_readonly("time", [](const IdentificationRecord& r) { return ToArray(r.time_s); },
                             "sample times [s] (copy)")
      .def_property_readonly("position",
                             [](const IdentificationRecord& r) { return ToArray(r.position_m); },
                             "quantized position [m] (copy)")
      .def_property_readonly("force", [](const IdentificationRecord& r) { return ToArray(r.force_N); },
                             "commanded force [N] (copy)")
      .def_readwrite("delta", &IdentificationRecord::delta_m, "encoder step [m]")
      .def_readwrite("period", &IdentificationRecord::period_s, "sample period [s]")
      .def_readwrite("max_force", &IdentificationRecord::max_force_N, "force limit [N], 0 = unknown")
      .def_readwrite("description", &IdentificationRecord::description)
      .def("__len__", [](const IdentificationRecord& r) { return r.time_s.size(); })
      .def(py::pickle(
          [](const IdentificationRecord& r) {
            return py::make_tuple(ToArray(r.time_s), ToArray(r.position_m), ToArray(r.force_N),
                                  r.delta_m, r.period_s, r.max_force_N, r.description);
          },
          [](py::tuple t) {
            IdentificationRecord r;
            r.time_s = FromArray(t[0].cast<py::array_t<double>>(), "time");
            r.position_m = FromArray(t[1].cast<py::array_t<double>>(), "position");
            r.force_N = FromArray(t[2].cast<py::array_t<double>>(), "force");
            r.delta_m = t[3].cast<double>();
            r.period_s = t[4].cast<double>();
            r.max_force_N = t[5].cast<double>();
            r.description = t[6].cast<std::string>();
            return r;
          }));

  py::class_<FitOptions>(m, "FitOptions", R"doc(
Options of fit_record (see hapticrig/sysid/fit.h). Units are in the names:
segment_length_s (0 = auto), friction_epsilon_m_s (0 = auto, a margin
epsilon_margin above c h/(2m)), l1_scale_counts / l1_refine_scale_counts
(SoftLOne scale of the l1 objective and its continuation, in counts), ...)doc")
      .def(py::init<>())
      .def_property(
          "objective", [](const FitOptions& o) { return std::string(sysid::ToString(o.objective)); },
          [](FitOptions& o, const std::string& s) { o.objective = sysid::ObjectiveFromString(s); },
          "\"l2\" or \"l1\"")
      .def_readwrite("segment_length_s", &FitOptions::segment_length_s)
      .def_readwrite("segment_travel_counts", &FitOptions::segment_travel_counts)
      .def_readwrite("substeps", &FitOptions::substeps)
      .def_readwrite("friction_epsilon_m_s", &FitOptions::friction_epsilon_m_s)
      .def_readwrite("epsilon_margin", &FitOptions::epsilon_margin)
      .def_readwrite("l1_scale_counts", &FitOptions::l1_scale_counts)
      .def_readwrite("l1_refine_scale_counts", &FitOptions::l1_refine_scale_counts)
      .def_readwrite("unquantized_scale_m", &FitOptions::unquantized_scale_m)
      .def_readwrite("warm_start_min_speed_m_s", &FitOptions::warm_start_min_speed_m_s)
      .def_readwrite("delay_s", &FitOptions::delay_s)
      .def_readwrite("estimate_delay", &FitOptions::estimate_delay)
      .def_readwrite("max_delay_s", &FitOptions::max_delay_s)
      .def_readwrite("max_num_iterations", &FitOptions::max_num_iterations)
      .def_readwrite("function_tolerance", &FitOptions::function_tolerance)
      .def_readwrite("parameter_tolerance", &FitOptions::parameter_tolerance)
      .def_readwrite("compute_covariance", &FitOptions::compute_covariance)
      .def_readwrite("bootstrap_resamples", &FitOptions::bootstrap_resamples)
      .def_readwrite("bootstrap_seed", &FitOptions::bootstrap_seed)
      .def_readwrite("bootstrap_max_iterations", &FitOptions::bootstrap_max_iterations)
      .def_readwrite("num_threads", &FitOptions::num_threads)
      .def_readwrite("autocorrelation_lags", &FitOptions::autocorrelation_lags)
      .def_readwrite("saturation_error_fraction", &FitOptions::saturation_error_fraction)
      .def_readwrite("saturation_warn_fraction", &FitOptions::saturation_warn_fraction)
      .def_property(
          "structure", [](const FitOptions& o) { return o.structure.Name(); },
          [](FitOptions& o, const std::string& s) { o.structure = ModelStructure::FromString(s); },
          "elements fitted beyond the rigid mass: \"rigid\" or amp_lag, mode, stiction joined "
          "by '+'")
      .def_readwrite("element_start", &FitOptions::element_start,
                     "starting element parameters (0 entries: warm start)")
      .def_readwrite("stribeck_factor", &FitOptions::stribeck_factor)
      .def_readwrite("spectrum_nfft", &FitOptions::spectrum_nfft)
      .def_readwrite("spectrum_peak_factor", &FitOptions::spectrum_peak_factor)
      .def("validate", &FitOptions::Validate, "Raise ValueError naming a bad field.");

  py::class_<FitSummary>(m, "FitSummary", "Ceres-style summary: message, usable flag, one line.")
      .def_readonly("usable", &FitSummary::usable)
      .def_readonly("message", &FitSummary::message)
      .def_readonly("warnings", &FitSummary::warnings)
      .def_readonly("termination_type", &FitSummary::termination_type)
      .def_readonly("iterations", &FitSummary::iterations)
      .def_readonly("initial_cost", &FitSummary::initial_cost)
      .def_readonly("final_cost", &FitSummary::final_cost)
      .def_readonly("fit_seconds", &FitSummary::fit_seconds, "wall time of the fit [s]")
      .def("brief_report", &FitSummary::BriefReport)
      .def("__repr__", [](const FitSummary& s) { return "FitSummary(" + s.BriefReport() + ")"; });

  py::class_<FitResult>(m, "FitResult", R"doc(
Result of fit_record: estimate (PhysicalParameters), warm_start, 1-sigma from
the scaled Ceres covariance (std_covariance, covariance_note says it assumes
white residuals) and from the segment bootstrap (std_bootstrap; NaN if off),
correlation matrix and its condition number, residual RMS [counts], fit
percent, residual autocorrelation, stuck fraction, outliers, summary.)doc")
      .def_property_readonly("objective",
                             [](const FitResult& r) { return std::string(sysid::ToString(r.objective)); })
      .def_readonly("estimate", &FitResult::estimate)
      .def_property_readonly("structure", [](const FitResult& r) { return r.structure.Name(); })
      .def_property_readonly("elements_kept",
                             [](const FitResult& r) { return r.structure.Elements(); })
      .def_readonly("elements", &FitResult::elements)
      .def_readonly("elements_std_covariance", &FitResult::elements_std_covariance)
      .def_readonly("elements_std_bootstrap", &FitResult::elements_std_bootstrap,
                    "element 1 sigma over the segment bootstrap (structured fits), NaN when not run")
      .def_readonly("residual_spectrum", &FitResult::residual_spectrum)
      .def_readonly("warm_start", &FitResult::warm_start)
      .def_readonly("std_covariance", &FitResult::std_covariance)
      .def_readonly("covariance_note", &FitResult::covariance_note)
      .def_property_readonly("correlation",
                             [](const FitResult& r) {
                               py::array_t<double> a({r.correlation_size, r.correlation_size});
                               std::copy(r.correlation.begin(), r.correlation.end(),
                                         a.mutable_data());
                               return a;
                             })
      .def_readonly("correlation_condition_number", &FitResult::correlation_condition_number)
      .def_readonly("std_bootstrap", &FitResult::std_bootstrap)
      .def_readonly("bootstrap_resamples", &FitResult::bootstrap_resamples)
      .def_readonly("epsilon_m_s", &FitResult::epsilon_m_s)
      .def_readonly("epsilon_limit_m_s", &FitResult::epsilon_limit_m_s)
      .def_readonly("substeps", &FitResult::substeps)
      .def_readonly("segment_length_samples", &FitResult::segment_length_samples)
      .def_readonly("num_segments", &FitResult::num_segments)
      .def_readonly("first_sample", &FitResult::first_sample)
      .def_readonly("num_samples_fitted", &FitResult::num_samples_fitted)
      .def_readonly("residual_rms_counts", &FitResult::residual_rms_counts)
      .def_readonly("residual_mean_abs_counts", &FitResult::residual_mean_abs_counts)
      .def_readonly("residual_unit_m", &FitResult::residual_unit_m)
      .def_readonly("fit_percent", &FitResult::fit_percent)
      .def_property_readonly("residual_autocorrelation",
                             [](const FitResult& r) { return ToArray(r.residual_autocorrelation); })
      .def_readonly("stuck_fraction", &FitResult::stuck_fraction)
      .def_readonly("outlier_count", &FitResult::outlier_count)
      .def_readonly("saturation_fraction", &FitResult::saturation_fraction)
      .def_readonly("l1_last_step_change", &FitResult::l1_last_step_change)
      .def_readonly("l1_mean_abs_residual_counts", &FitResult::l1_mean_abs_residual_counts)
      .def_property_readonly("predicted_position",
                             [](const FitResult& r) { return ToArray(r.predicted_position_m); },
                             "model position over the record [m], NaN where not fitted")
      .def_readonly("summary", &FitResult::summary)
      .def("__repr__", [](const FitResult& r) {
        return py::str("FitResult({}: m={} kg, b={} Ns/m, c={} N, td={} s; {})")
            .format(sysid::ToString(r.objective), r.estimate.m_kg, r.estimate.b_Ns_per_m,
                    r.estimate.c_N, r.estimate.td_s, r.summary.BriefReport());
      });

  py::class_<PredictionResult>(m, "PredictionResult",
                               "Held-out error: residual RMS [counts], fit percent, samples.")
      .def_readonly("residual_rms_counts", &PredictionResult::residual_rms_counts)
      .def_readonly("fit_percent", &PredictionResult::fit_percent)
      .def_readonly("num_samples", &PredictionResult::num_samples)
      .def_readonly("residual_sum_squares_counts2",
                    &PredictionResult::residual_sum_squares_counts2);

  m.def(
      "fit_record",
      [](const IdentificationRecord& r, const FitOptions& o) {
        return Interruptible(o, [&r](const FitOptions& io) { return sysid::FitRecord(r, io); });
      },
      py::arg("record"), py::arg("options") = FitOptions{},
        "Fit m, b, c (and td) to one record by multiple-shooting output error (Ceres).\n"
        "Raises ValueError for records that cannot give a model (NaN, never moves,\n"
        "saturated, too short, non-uniform).");
  m.def("evaluate_on_record",
        [](const IdentificationRecord& r, const PhysicalParameters& p, const FitOptions& o,
           const ElementParameters& e) {
          return Interruptible(
              o, [&](const FitOptions& io) { return sysid::EvaluateOnRecord(r, p, e, io); });
        },
        py::arg("record"), py::arg("parameters"), py::arg("options") = FitOptions{},
        py::arg("elements") = ElementParameters{},
        "Error of fixed parameters (and, with options.structure, elements) on a record\n"
        "(segment states refitted): held-out check.");
  m.def("check_record", &sysid::CheckRecord, py::arg("record"), py::arg("options") = FitOptions{},
        "Warnings for a record; raises ValueError if it cannot be fitted.");

  py::class_<sysid::SelectionOptions>(m, "SelectionOptions", R"doc(
Options of select_structure: which elements to try (try_amp_lag, try_mode,
try_stiction) and the criterion's thresholds (min_bic_gain: held-out dBIC,
min_rss_reduction: relative held-out RSS reduction).)doc")
      .def(py::init<>())
      .def_readwrite("try_amp_lag", &sysid::SelectionOptions::try_amp_lag)
      .def_readwrite("try_mode", &sysid::SelectionOptions::try_mode)
      .def_readwrite("try_stiction", &sysid::SelectionOptions::try_stiction)
      .def_readwrite("min_bic_gain", &sysid::SelectionOptions::min_bic_gain)
      .def_readwrite("min_rss_reduction", &sysid::SelectionOptions::min_rss_reduction)
      .def_readwrite("min_stiction_excess", &sysid::SelectionOptions::min_stiction_excess)
      .def_readwrite("max_mode_zeta", &sysid::SelectionOptions::max_mode_zeta,
                     "a mode is kept only with zeta below this (0.7: a resonance peak)")
      .def("validate", &sysid::SelectionOptions::Validate);

  py::class_<sysid::CandidateScore>(m, "CandidateScore",
                                    "One candidate structure's fit and held-out scores.")
      .def_property_readonly("structure",
                             [](const sysid::CandidateScore& c) { return c.structure.Name(); })
      .def_readonly("estimate", &sysid::CandidateScore::estimate)
      .def_readonly("elements", &sysid::CandidateScore::elements)
      .def_readonly("fit_rms_counts", &sysid::CandidateScore::fit_rms_counts)
      .def_readonly("held_out_rms_counts", &sysid::CandidateScore::held_out_rms_counts)
      .def_readonly("held_out_rss_counts2", &sysid::CandidateScore::held_out_rss_counts2)
      .def_readonly("held_out_samples", &sysid::CandidateScore::held_out_samples)
      .def_readonly("bic_gain", &sysid::CandidateScore::bic_gain)
      .def_readonly("rss_reduction", &sysid::CandidateScore::rss_reduction)
      .def_readonly("accepted", &sysid::CandidateScore::accepted)
      .def_readonly("base", &sysid::CandidateScore::base)
      .def_readonly("verdict", &sysid::CandidateScore::verdict)
      .def_readonly("fit_warnings", &sysid::CandidateScore::fit_warnings);

  py::class_<sysid::StructureSelection>(m, "StructureSelection", R"doc(
Result of select_structure: structure (the name, e.g. "mode"), elements (the
list kept), candidates (CandidateScore, in the order tried), reasons (why
each element was kept or dropped), warnings, criterion and coverage (stated),
the excited band [Hz] and the chosen fit's residual peaks.)doc")
      .def_property_readonly("structure",
                             [](const sysid::StructureSelection& s) { return s.structure.Name(); })
      .def_property_readonly("elements",
                             [](const sysid::StructureSelection& s) { return s.structure.Elements(); })
      .def_readonly("candidates", &sysid::StructureSelection::candidates)
      .def_readonly("reasons", &sysid::StructureSelection::reasons)
      .def_readonly("warnings", &sysid::StructureSelection::warnings)
      .def_readonly("criterion", &sysid::StructureSelection::criterion)
      .def_readonly("coverage", &sysid::StructureSelection::coverage)
      .def_readonly("excited_low_hz", &sysid::StructureSelection::excited_low_hz)
      .def_readonly("excited_high_hz", &sysid::StructureSelection::excited_high_hz)
      .def_readonly("residual_peaks", &sysid::StructureSelection::residual_peaks)
      .def_readonly("seconds", &sysid::StructureSelection::seconds);

  m.def(
      "select_structure",
      [](const std::vector<IdentificationRecord>& records, const FitOptions& o,
         const sysid::SelectionOptions& selection) {
        return Interruptible(o, [&](const FitOptions& io) {
          return sysid::SelectStructure(records, io, selection);
        });
      },
      py::arg("records"), py::arg("options") = FitOptions{},
      py::arg("selection") = sysid::SelectionOptions{},
        "Choose the plant elements the records support by forward selection on a held-out\n"
        "trial (see hapticrig/sysid/select_structure.h). Raises ValueError for no records.");

  m.def("identification_record_from_log", &sysid::IdentificationRecordFromLog, py::arg("path"),
        py::call_guard<py::gil_scoped_release>(),
        "The IdentificationRecord of an excitation trial log (ticks with a fresh sample:\n"
        "x_hat_m and force_command_N; T, delta and max_force from the header). Raises\n"
        "RuntimeError for a file that is not an intact excitation log.");

}

const Registrar kReg(40, "sysid", &InitSysid);

}  // namespace
}  // namespace hapticrig::bindings
