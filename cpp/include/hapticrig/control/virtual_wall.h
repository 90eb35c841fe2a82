#pragma once
/// @file
/// A unilateral virtual wall: the spring-damper of Eq. (15) acting only on
/// penetration. With direction s = +1 the wall occupies x > x_w, with s = -1
/// x < x_w. Penetration p_i = s (x̂_i - x_w); the velocity estimate
/// v̂_i = H^n D x̂_i runs all the time so it is valid on contact;
///
///   u_i = max(0, K p_i + B s v̂_i) if p_i > 0, else 0;   F_a,i = -s u_{i-k}.
///
/// The wall only pushes out of itself, never pulls. Input x̂_i [m], output F_a,i [N].
#include <vector>

#include "hapticrig/control/control_law.h"
#include "hapticrig/control/spring_damper_law.h"

namespace hapticrig {

struct VirtualWallParameters {
  SpringDamperParameters contact;  ///< K, B, f0, n, k, T of the wall
  double wall_position_m = 0.0;    ///< x_w [m], finite
  int direction = 1;               ///< +1: wall at x > x_w; -1: wall at x < x_w

  void Validate() const;
};

class VirtualWall final : public ControlLaw {
 public:
  explicit VirtualWall(const VirtualWallParameters& params);

  double Update(double x_hat_m) noexcept override;
  void Reset() noexcept override;
  double velocity_estimate_m_s() const noexcept override;

  /// q(0..n-1) of the law in contact (the spring-damper Q(z) of Eq. 15),
  /// which is what the quantization analysis applies near the wall.
  std::vector<double> ImpulseResponse(std::size_t n) const;

  const VirtualWallParameters& parameters() const noexcept { return p_; }
  /// The contact gains; SetGains changes them as SpringDamperLaw::SetGains does.
  bool GetGains(SpringDamperGains* out) const noexcept override;
  bool SetGains(const SpringDamperGains& gains) noexcept override;

 private:
  VirtualWallParameters p_;
  double s_ = 1;
  bool damped_ = false;
  VelocityFilter filter_;
  DelayLine delay_;
  double v_hat_ = 0;
  double x_last_ = 0;
};

}  // namespace hapticrig
