#pragma once
/// @file
/// Which plant elements the data supports (issue 14): forward selection over
/// the candidates rigid, + amplifier lag, + structural mode, + stiction,
/// judged on a held-out trial, never on the truth.
///
/// Criterion. Each candidate structure S is fitted (FitRecord with
/// options.structure = S) on the fit trial and its parameters are scored on
/// the held-out trial (EvaluateOnRecord: only the segment states refitted),
/// giving the held-out residual sum of squares RSS(S) over N samples. An
/// element E is added to the current structure S when, on the held-out
/// trial,
///   ΔBIC = N ln(RSS(S) / RSS(S + E)) - k_E ln N  >=  min_bic_gain   and
///   1 - RSS(S + E) / RSS(S)                     >=  min_rss_reduction,
/// (k_E = the element's number of parameters: mode 3, lag 1, stiction 1),
/// and its fitted parameters are not at a bound of their range (a mode at
/// the edge of the band, a lag at the largest bandwidth, stiction at c say
/// the data does not show them; stiction also needs c_static >= (1 +
/// min_stiction_excess) c, and a mode ζ < max_mode_zeta). ΔBIC on held-out data penalises what an
/// element could only fit by overfitting the fit trial; the relative
/// reduction keeps elements that matter (quantized records make tiny
/// improvements "significant"). Of the elements that pass, the one with the
/// largest ΔBIC is added and the search repeats from the new structure
/// until none passes. With two or more records the fit trial is records[0]
/// and the held-out trial records[1]; with one record the record's first
/// and second halves play those roles.
///
/// Coverage. The record's excited band (its force spectrum within 1e-3 of
/// its maximum) bounds what can be found: a mode above it is not visible,
/// and the selection says so (the band is in the result and a warning names
/// it); a residual-spectrum peak the chosen structure leaves is a warning.
#include <string>
#include <vector>

#include "hapticrig/sysid/fit.h"

namespace hapticrig::sysid {

struct SelectionOptions {
  bool try_amp_lag = true;
  bool try_mode = true;
  bool try_stiction = true;
  double min_bic_gain = 10.0;       ///< ΔBIC on the held-out trial to add an element
  double min_rss_reduction = 0.10;  ///< relative held-out RSS reduction to add an element
  /// Stiction is kept only with c_static >= (1 + this) c: the smoothed fit's
  /// Stribeck term also absorbs some of the error of smoothing an exact stick
  /// (with the breakaway cycles of the default excitation, up to 1.15 c on
  /// sim:// Phantoms without stiction, rigid or with a mode; 1.25 c fitted
  /// for a true c_static = 1.3 c).
  double min_stiction_excess = 0.20;
  /// A mode is kept only with ζ < this: at ζ >= 1/√2 its response has no
  /// resonance peak, and what such a "mode" fits is not a resonance (on a
  /// device with stiction an overdamped mode with a tiny handle mass mimics
  /// the stick of the breakaway cycles).
  double max_mode_zeta = 0.7;
  void Validate() const;
};

/// One candidate structure's scores.
struct CandidateScore {
  ModelStructure structure;
  PhysicalParameters estimate;  ///< its fit on the fit trial
  ElementParameters elements;
  double fit_rms_counts = 0.0;       ///< residual RMS on the fit trial
  double held_out_rms_counts = 0.0;  ///< residual RMS on the held-out trial
  double held_out_rss_counts2 = 0.0;
  int held_out_samples = 0;
  double bic_gain = 0.0;       ///< ΔBIC against the structure it extends (0 for rigid)
  double rss_reduction = 0.0;  ///< 1 - RSS / RSS(base)
  bool accepted = false;
  std::string base;            ///< the structure it extends
  std::string verdict;         ///< why it was kept or not
  std::vector<std::string> fit_warnings;
};

struct StructureSelection {
  ModelStructure structure;                ///< the elements kept
  std::vector<CandidateScore> candidates;  ///< in the order tried
  std::vector<std::string> reasons;        ///< one line per element kept or dropped
  std::vector<std::string> warnings;       ///< coverage and unexplained resonances
  std::string criterion;                   ///< the criterion, stated
  std::string coverage;                    ///< the excited band and what lies beyond it
  double excited_low_hz = 0.0, excited_high_hz = 0.0;
  std::vector<SpectralPeak> residual_peaks;  ///< of the chosen structure on the fit trial
  double seconds = 0.0;
};

/// Selects the structure (see the file comment). `options` are the fit
/// options of every candidate fit (objective, substeps, delay, ...; its
/// structure is ignored). Throws std::invalid_argument for no records or
/// records the fit refuses.
StructureSelection SelectStructure(const std::vector<IdentificationRecord>& records,
                                   const FitOptions& options,
                                   const SelectionOptions& selection = {});

}  // namespace hapticrig::sysid
