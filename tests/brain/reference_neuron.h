// High-accuracy reference for the LIF models of docs/model.md §3.2-3.5: adaptive Dormand-Prince
// RK45 between grid points (tolerance 1e-8), input jumps and threshold tests at grid points in the
// order of docs/model.md §3.5. Test code only.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "brain_server/neurons.h"

namespace vorloop::brain::testing {

struct GridEvent {
  int64_t step;  ///< jump applied at the end of this step
  int channel;   ///< 0 ex, 1 in, 2 third
  double w_nS;
};

class ReferenceNeuron {
 public:
  ReferenceNeuron(NeuronModel model, const LifParams& p, double h_ms)
      : model_(model), p_(p), h_ms_(h_ms) {
    y_ = {p.V_init_mV, 0, 0, 0, 0, 0};
    n_ref_ = static_cast<int>(std::floor(p.t_ref_ms / h_ms + 0.5));
  }

  /// Advances step k; `jump[c]` = sum of weights arriving at the end of step k. Returns spike.
  bool Step(const std::array<double, 3>& jump) {
    Integrate(0.0, h_ms_);
    const bool alpha = model_ == NeuronModel::kIafCondAlpha;
    if (!alpha) {
      for (int c = 0; c < 3; ++c) y_[1 + c] += jump[c];
    }
    bool spike = false;
    if (ref_ > 0) {
      --ref_;
      y_[0] = p_.V_reset_mV;
    } else if (y_[0] >= p_.V_th_mV) {
      ref_ = n_ref_;
      y_[0] = p_.V_reset_mV;
      spike = true;
    }
    if (alpha) {
      y_[4] += jump[0] * std::exp(1.0) / p_.tau_ex_ms;
      y_[5] += jump[1] * std::exp(1.0) / p_.tau_in_ms;
    }
    return spike;
  }
  double v_mV() const { return y_[0]; }
  /// Integrates `duration` ms without any jump or threshold test (for fine sampling of PSPs).
  void Free(double duration_ms) { Integrate(0.0, duration_ms); }

 private:
  using State = std::array<double, 6>;  // V, g_ex, g_in, g_3, gamma_ex, gamma_in

  State Deriv(const State& y) const {
    State d{};
    d[0] = (-p_.g_L_nS * (y[0] - p_.E_L_mV) - y[1] * (y[0] - p_.E_ex_mV) -
            y[2] * (y[0] - p_.E_in_mV) - y[3] * (y[0] - p_.E_3_mV) + p_.I_e_pA) /
           p_.C_m_pF;
    if (model_ == NeuronModel::kIafCondAlpha) {
      d[4] = -y[4] / p_.tau_ex_ms;
      d[5] = -y[5] / p_.tau_in_ms;
      d[1] = y[4] - y[1] / p_.tau_ex_ms;
      d[2] = y[5] - y[2] / p_.tau_in_ms;
    } else {
      d[1] = -y[1] / p_.tau_ex_ms;
      d[2] = -y[2] / p_.tau_in_ms;
      d[3] = -y[3] / p_.tau_3_ms;
    }
    return d;
  }

  void Integrate(double t0, double t1) {
    // Dormand-Prince 5(4) with the standard step-size controller; ends exactly at t1.
    static constexpr double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45,
                            a42 = -56.0 / 15, a43 = 32.0 / 9, a51 = 19372.0 / 6561,
                            a52 = -25360.0 / 2187, a53 = 64448.0 / 6561, a54 = -212.0 / 729,
                            a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
                            a64 = 49.0 / 176, a65 = -5103.0 / 18656, b1 = 35.0 / 384,
                            b3 = 500.0 / 1113, b4 = 125.0 / 192, b5 = -2187.0 / 6784,
                            b6 = 11.0 / 84, e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920,
                            e5 = -17253.0 / 339200, e6 = 22.0 / 525, e7 = -1.0 / 40;
    constexpr double tol = 1e-8;
    double t = t0;
    double dt = std::min(dt_, t1 - t0);
    while (t < t1) {
      dt = std::min(dt, t1 - t);
      const State& y = y_;
      auto axpy = [&y](std::initializer_list<std::pair<double, const State*>> terms, double h) {
        State r = y;
        for (const auto& [c, k] : terms) {
          for (size_t i = 0; i < r.size(); ++i) r[i] += h * c * (*k)[i];
        }
        return r;
      };
      const State k1 = Deriv(y);
      const State k2 = Deriv(axpy({{a21, &k1}}, dt));
      const State k3 = Deriv(axpy({{a31, &k1}, {a32, &k2}}, dt));
      const State k4 = Deriv(axpy({{a41, &k1}, {a42, &k2}, {a43, &k3}}, dt));
      const State k5 = Deriv(axpy({{a51, &k1}, {a52, &k2}, {a53, &k3}, {a54, &k4}}, dt));
      const State k6 =
          Deriv(axpy({{a61, &k1}, {a62, &k2}, {a63, &k3}, {a64, &k4}, {a65, &k5}}, dt));
      const State y5 = axpy({{b1, &k1}, {b3, &k3}, {b4, &k4}, {b5, &k5}, {b6, &k6}}, dt);
      const State k7 = Deriv(y5);
      double err = 0.0;
      for (size_t i = 0; i < y5.size(); ++i) {
        const double e =
            dt * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
        err = std::max(err, std::fabs(e) / (tol + tol * std::fabs(y5[i])));
      }
      if (err <= 1.0) {
        t += dt;
        y_ = y5;
      }
      const double factor = err == 0.0 ? 5.0 : std::clamp(0.9 * std::pow(err, -0.2), 0.2, 5.0);
      const double next = dt * factor;
      if (err <= 1.0 && t < t1) dt_ = next;
      dt = next;
    }
  }

  NeuronModel model_;
  LifParams p_;
  double h_ms_;
  State y_;
  double dt_{0.01};
  int ref_{0};
  int n_ref_{2};
};

}  // namespace vorloop::brain::testing
