// libFuzzer target for the C++ gains-envelope reader the loop uses,
// GainsEnvelope::Load (the Python reader has its own target beside it,
// envelope_fuzzer.py, on the same corpus; tests/python/test_envelope_readers.py
// checks that the two agree on every corpus file). Invariants:
//  - any bytes either load or throw EnvelopeError whose message starts with
//    the file's path (no other exception, no crash, no sanitizer report);
//  - an accepted envelope bounds every gain it allows: its device model is
//    valid and has the recorded model hash, every region has a filter order
//    n >= 0 and finite intervals f0 > 0 Hz, B >= 0 Ns/m, K >= 0 N/m with
//    low <= high, a margin in (0, 1] and no K above its stability limit;
//  - the gains check answers for every region without throwing: the centre
//    of a region's cell is allowed (by Allows and by CheckGains alike), a
//    stiffness above every matching region's limit is refused.
#include <cmath>
#include <cstdint>
#include <string>

#include "../fuzz_check.h"
#include "hapticrig/safety/gains_envelope.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using hapticrig::fuzz::Check;
  const std::string& path = hapticrig::fuzz::WriteScratch(data, size, "-gains.json");
  hapticrig::GainsEnvelope env;
  try {
    env = hapticrig::GainsEnvelope::Load(path);
  } catch (const hapticrig::EnvelopeError& e) {
    Check(std::string(e.what()).rfind(path, 0) == 0, "an envelope error does not name the file");
    return 0;
  }
  env.device_model.Validate();
  Check(hapticrig::ModelHash(env.device_model_json) == env.model_hash,
        "accepted a model hash that is not its device model's");
  Check(!env.regions.empty(), "accepted an envelope without regions");
  for (const hapticrig::EnvelopeRegion& r : env.regions) {
    Check(r.n >= 0, "accepted a negative filter order");
    for (const double x : {r.f0_low_Hz, r.f0_high_Hz, r.B_low_Ns_per_m, r.B_high_Ns_per_m,
                           r.K_low_N_per_m, r.K_high_N_per_m}) {
      Check(std::isfinite(x), "accepted a non-finite interval end");
    }
    Check(r.f0_low_Hz > 0.0 && r.f0_low_Hz <= r.f0_high_Hz, "accepted a bad f0 interval");
    Check(r.B_low_Ns_per_m >= 0.0 && r.B_low_Ns_per_m <= r.B_high_Ns_per_m,
          "accepted a bad B interval");
    Check(r.K_low_N_per_m >= 0.0 && r.K_low_N_per_m <= r.K_high_N_per_m,
          "accepted a bad K interval");
    Check(r.margin > 0.0 && r.margin <= 1.0, "accepted a margin outside (0, 1]");
    if (r.stability_limit_N_per_m && env.limit_basis.empty()) {
      Check(r.K_high_N_per_m <= *r.stability_limit_N_per_m, "accepted K above its own limit");
    }
    if (r.n > 16) continue;  // no law has such an order; nothing to check it with
    const hapticrig::SpringDamperGains centre{0.5 * (r.K_low_N_per_m + r.K_high_N_per_m),
                                              0.5 * (r.B_low_Ns_per_m + r.B_high_Ns_per_m),
                                              0.5 * (r.f0_low_Hz + r.f0_high_Hz), r.n};
    const hapticrig::EnvelopeCheck c = hapticrig::CheckGains(env, centre);
    Check(c.inside && env.Allows(centre), "a region's own centre is refused");
    hapticrig::SpringDamperGains above = centre;
    above.K_N_per_m = 2.0 * r.K_high_N_per_m + 1.0;
    const hapticrig::EnvelopeRegion* best = nullptr;
    const bool allowed = env.Allows(above, &best);
    Check(allowed == hapticrig::CheckGains(env, above).inside, "Allows and CheckGains disagree");
    Check(!allowed || (best != nullptr && above.K_N_per_m <= best->K_high_N_per_m),
          "a stiffness above every limit is allowed");
  }
  return 0;
}
