#include "hapticrig/safety/gain_guard.h"

#include <algorithm>
#include <cmath>

#include "hapticrig/common/check.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/logging/log_record.h"

namespace hapticrig {

namespace {

nlohmann::json GainsJson(const SpringDamperGains& g) {
  return {{"K_N_per_m", g.K_N_per_m}, {"B_Ns_per_m", g.B_Ns_per_m}, {"f0_Hz", g.f0_Hz},
          {"n", g.n}};
}

std::string Where(const std::string& source, std::size_t i) {
  return source + ": step " + std::to_string(i);
}

double StepNumber(const nlohmann::json& s, const char* key, const std::string& where,
                  double fallback) {
  if (!s.contains(key)) return fallback;
  const nlohmann::json& v = s.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    ThrowInvalid(where, ": '", key, "' must be a finite number, got ", v.dump());
  }
  return v.get<double>();
}

constexpr std::size_t kListedEvents = 100;

}  // namespace

std::vector<GainStep> ParseGainSchedule(const nlohmann::json& j, const std::string& source,
                                        const SpringDamperGains& start) {
  const nlohmann::json* list = &j;
  if (j.is_object()) {
    if (!j.contains("steps")) {
      ThrowInvalid(source, ": a gain schedule is a list of steps or {\"steps\": [...]}, got an "
                   "object without 'steps'");
    }
    list = &j.at("steps");
  }
  if (!list->is_array()) {
    ThrowInvalid(source, ": a gain schedule is a list of steps, got ", list->dump());
  }
  static const char* kKeys[] = {"t_s", "K_N_per_m", "B_Ns_per_m", "f0_Hz", "n", "ramp_s"};
  std::vector<GainStep> out;
  SpringDamperGains prev = start;
  for (std::size_t i = 0; i < list->size(); ++i) {
    const nlohmann::json& s = (*list)[i];
    const std::string where = Where(source, i);
    if (!s.is_object()) ThrowInvalid(where, ": a step must be an object, got ", s.dump());
    for (auto it = s.begin(); it != s.end(); ++it) {
      if (std::find_if(std::begin(kKeys), std::end(kKeys),
                       [&](const char* k) { return it.key() == k; }) == std::end(kKeys)) {
        ThrowInvalid(where, ": unknown field '", it.key(),
                     "'; a step has t_s [s], K_N_per_m, B_Ns_per_m, f0_Hz, n, ramp_s [s]");
      }
    }
    if (!s.contains("t_s")) ThrowInvalid(where, ": missing 't_s' (when the step starts [s])");
    GainStep step;
    step.t_s = StepNumber(s, "t_s", where, 0.0);
    step.ramp_s = StepNumber(s, "ramp_s", where, 0.0);
    step.gains = prev;
    step.gains.K_N_per_m = StepNumber(s, "K_N_per_m", where, prev.K_N_per_m);
    step.gains.B_Ns_per_m = StepNumber(s, "B_Ns_per_m", where, prev.B_Ns_per_m);
    step.gains.f0_Hz = StepNumber(s, "f0_Hz", where, prev.f0_Hz);
    if (s.contains("n")) {
      const nlohmann::json& n = s.at("n");
      if (!n.is_number_integer() || n.get<std::int64_t>() < 0 || n.get<std::int64_t>() > 16) {
        ThrowInvalid(where, ": 'n' must be an integer filter order in [0, 16], got ", n.dump());
      }
      step.gains.n = n.get<int>();
    }
    out.push_back(step);
    prev = step.gains;
  }
  GainGuardOptions check;
  check.schedule = out;
  try {
    check.Validate();
  } catch (const std::invalid_argument& e) {
    ThrowInvalid(source, ": ", e.what());
  }
  return out;
}

void GainGuardOptions::Validate() const {
  double end_s = 0.0;
  for (std::size_t i = 0; i < schedule.size(); ++i) {
    const GainStep& s = schedule[i];
    const std::string where = "gain schedule step " + std::to_string(i);
    if (!std::isfinite(s.t_s) || s.t_s < 0.0) {
      ThrowInvalid(where, ": t_s must be a finite time >= 0 [s], got ", s.t_s);
    }
    if (!std::isfinite(s.ramp_s) || s.ramp_s < 0.0) {
      ThrowInvalid(where, ": ramp_s must be a finite duration >= 0 [s], got ", s.ramp_s);
    }
    if (i > 0 && s.t_s < end_s) {
      ThrowInvalid(where, ": t_s = ", s.t_s, " s starts before the previous step ends (",
                   end_s, " s); order the steps by time and let ramps finish");
    }
    if (!ValidSpringDamperGains(s.gains)) {
      ThrowInvalid(where, ": invalid gains K = ", s.gains.K_N_per_m, " N/m, B = ",
                   s.gains.B_Ns_per_m, " Ns/m, f0 = ", s.gains.f0_Hz, " Hz, n = ", s.gains.n,
                   " (K and B finite, n in [0, 16], f0 > 0 when n > 0 and B != 0)");
    }
    end_s = s.t_s + s.ramp_s;
  }
}

GainGuard::GainGuard(const GainGuardOptions& options) : options_(options) {
  options_.Validate();
  if (!options_.envelope_path.empty()) envelope_ = GainsEnvelope::Load(options_.envelope_path);
}

void GainGuard::Admit(const DeviceInfo& device, ControlLaw& law, double rate_hz) {
  CheckPositive(rate_hz, "loop rate rate_hz", "Hz");
  has_gains_ = law.GetGains(&initial_);
  if (!options_.schedule.empty() && !has_gains_) {
    ThrowInvalid("a gain schedule changes K, B, f0 and n, and this law has none (an LTI or "
                 "Python law); drop the schedule or run a spring-damper or wall law");
  }
  current_ = initial_;
  violations_.clear();
  if (envelope_) {
    DeviceBinding binding{device.uri, device.serial, options_.model_file, options_.model};
    violations_ = CheckDevice(*envelope_, binding);
    if (has_gains_) {
      initial_check_ = CheckGains(*envelope_, initial_);
      violations_.insert(violations_.end(), initial_check_.violations.begin(),
                         initial_check_.violations.end());
    } else {
      initial_check_ = EnvelopeCheck{};
      violations_.push_back(
          "the envelope bounds spring-damper gains (K, B, f0, n); an LTI law has none, so it "
          "cannot be checked");
    }
    if (!violations_.empty() && !options_.unsafe) {
      std::string text;
      for (const std::string& v : violations_) text += (text.empty() ? "" : "; ") + v;
      throw GainsRefused("gains refused by " + envelope_->path + ": " + text +
                         " (pass --unsafe to run anyway)");
    }
  }
  // One change per tick of a ramp (K and B linear, f0 and n from its start).
  changes_.clear();
  SpringDamperGains prev = initial_;
  for (std::size_t i = 0; i < options_.schedule.size(); ++i) {
    const GainStep& s = options_.schedule[i];
    const auto tick0 = static_cast<std::uint64_t>(std::llround(s.t_s * rate_hz));
    const std::uint64_t m =
        s.ramp_s > 0.0 ? std::max<std::uint64_t>(1, std::llround(s.ramp_s * rate_hz)) : 1;
    for (std::uint64_t j = 1; j <= m; ++j) {
      SpringDamperGains g = s.gains;
      if (j < m) {
        const double f = static_cast<double>(j) / static_cast<double>(m);
        g.K_N_per_m = prev.K_N_per_m + f * (s.gains.K_N_per_m - prev.K_N_per_m);
        g.B_Ns_per_m = prev.B_Ns_per_m + f * (s.gains.B_Ns_per_m - prev.B_Ns_per_m);
      }
      changes_.push_back(Change{tick0 + j - 1, g, static_cast<std::uint32_t>(i)});
    }
    prev = s.gains;
  }
  std::stable_sort(changes_.begin(), changes_.end(),
                   [](const Change& a, const Change& b) { return a.tick < b.tick; });
  events_.clear();
  events_.reserve(changes_.size());
  next_ = 0;
  applied_ = refused_ = 0;
  last_refused_ = false;
  rate_hz_ = rate_hz;
  law_ = &law;
}

std::uint32_t GainGuard::OnTick(std::uint64_t tick) noexcept {
  std::uint32_t flags = 0;
  while (next_ < changes_.size() && changes_[next_].tick <= tick) {
    const Change& c = changes_[next_++];
    const bool inside = !envelope_ || envelope_->Allows(c.gains);
    bool applied = false, law_rejected = false;
    if (inside || options_.unsafe) {
      applied = law_->SetGains(c.gains);
      law_rejected = !applied;
    }
    if (applied) {
      ++applied_;
      current_ = c.gains;
      flags |= kFlagGainChanged;
    } else {
      ++refused_;
      flags |= kFlagGainRefused;
    }
    // Every refusal and every step's first change is an event; the other
    // applied ticks of a ramp are counted only.
    const bool first_of_step = next_ == 1 || changes_[next_ - 2].step != c.step;
    if ((!applied || first_of_step || last_refused_) && events_.size() < events_.capacity()) {
      events_.push_back(Event{tick, c.step, c.gains, applied, inside && !law_rejected, law_rejected});
    }
    last_refused_ = !applied;
  }
  return flags;
}

nlohmann::json GainGuard::HeaderJson() const {
  nlohmann::json j;
  j["unsafe"] = options_.unsafe;
  if (envelope_) {
    j["envelope"] = envelope_->Describe();
    nlohmann::json check = initial_check_.ToJson();
    check["violations"] = violations_;
    check["inside"] = violations_.empty();
    j["check"] = check;
  } else {
    j["envelope"] = nullptr;
  }
  j["model_file"] = options_.model_file.empty() ? nlohmann::json() : nlohmann::json(options_.model_file);
  if (options_.model_file.empty() && options_.model) j["model"] = options_.model->name;
  j["initial_gains"] = has_gains_ ? GainsJson(initial_) : nlohmann::json();
  nlohmann::json steps = nlohmann::json::array();
  for (const GainStep& s : options_.schedule) {
    nlohmann::json st = GainsJson(s.gains);
    st["t_s"] = s.t_s;
    st["ramp_s"] = s.ramp_s;
    steps.push_back(st);
  }
  j["schedule"] = steps;
  return j;
}

nlohmann::json GainGuard::SummaryJson() const {
  nlohmann::json j = HeaderJson();
  j["changes_applied"] = applied_;
  j["changes_refused"] = refused_;
  j["changes_pending"] = changes_.size() - next_;
  nlohmann::json events = nlohmann::json::array();
  for (std::size_t i = 0; i < events_.size() && i < kListedEvents; ++i) {
    const Event& e = events_[i];
    nlohmann::json ev = GainsJson(e.requested);
    ev["tick"] = e.tick;
    ev["t_s"] = rate_hz_ > 0.0 ? static_cast<double>(e.tick) / rate_hz_ : 0.0;
    ev["step"] = e.step;
    ev["applied"] = e.applied;
    ev["inside"] = e.inside;
    std::string what;
    if (e.law_rejected) {
      what = "the law rejected the gains";
    } else if (!e.inside) {
      const EnvelopeCheck c = CheckGains(*envelope_, e.requested);
      for (const std::string& v : c.violations) what += (what.empty() ? "" : "; ") + v;
      what = (e.applied ? "applied outside the envelope (unsafe): " : "refused, the last allowed "
                                                                      "gains stay: ") + what;
    } else {
      what = "applied";
    }
    ev["message"] = what;
    events.push_back(ev);
  }
  j["events"] = events;
  j["events_not_listed"] = events_.size() > kListedEvents ? events_.size() - kListedEvents : 0;
  j["final_gains"] = has_gains_ ? GainsJson(current_) : nlohmann::json();
  return j;
}

}  // namespace hapticrig
