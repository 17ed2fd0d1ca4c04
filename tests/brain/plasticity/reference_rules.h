// Literal per-synapse algorithms of docs/model.md §5.1 (stdp_sin_synapse) and 5.2 (stdp_cos_synapse
// + VN teaching trace), written as directly as docs/model.md §5.1/§5.2 state them: every synapse
// owns its trace, every postsynaptic cell keeps its whole stamp history, exact double-precision
// exp/sin/cos, and the docs/model.md §5.4 cut-off (a trace is reset to 0 when one update spans a
// decay exponent > 20). Test-only: slow and allocating on purpose.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "brain_server/plasticity/plasticity.h"

namespace vorloop::brain::testing {

inline double RefClip(double w, double lo, double hi) { return std::min(std::max(w, lo), hi); }

/// stdp_sin_synapse, one object per projection, but each synapse with its own state.
class RefPfPc {
 public:
  RefPfPc(const PfPcParams& p, const CsrTopology& topo, int n_post, double w0)
      : p_(p), topo_(topo), stamps_(static_cast<size_t>(n_post)) {
    m_ = p.exponent / 2;
    const double n = p.exponent;
    beta_ = std::atan(n) / p.peak_ms;
    f_ = 1.0 / (std::exp(-std::atan(n)) * std::pow(std::sin(std::atan(n)), n));
    // sin^{2m}(x) = 2^{-2m} [C(2m,m) + 2 Σ_k (-1)^k C(2m,m-k) cos(2kx)]
    c_.assign(static_cast<size_t>(m_) + 1, 0.0);
    auto binom = [](int nn, int k) {
      double r = 1.0;
      for (int i = 1; i <= k; ++i) r = r * (nn - k + i) / i;
      return r;
    };
    const double scale = std::pow(2.0, -p.exponent);
    c_[0] = binom(p.exponent, m_) * scale;
    for (int k = 1; k <= m_; ++k) {
      c_[static_cast<size_t>(k)] = 2.0 * ((k % 2) ? -1.0 : 1.0) * binom(p.exponent, m_ - k) * scale;
    }
    syn_.resize(topo.post.size());
    for (auto& s : syn_) {
      s.w = w0;
      s.c.assign(static_cast<size_t>(m_) + 1, 0.0);
      s.s.assign(static_cast<size_t>(m_) + 1, 0.0);
    }
  }

  void RecordComplexSpike(int32_t post, int64_t tick) {
    stamps_[static_cast<size_t>(post)].push_back(tick);
  }

  std::vector<double> OnPreSpike(int32_t pre, int64_t t, int multiplicity) {
    const int reps = p_.counts_multiplicity ? multiplicity : 1;
    std::vector<double> row;
    for (int32_t j = topo_.row_begin[static_cast<size_t>(pre)];
         j < topo_.row_begin[static_cast<size_t>(pre) + 1]; ++j) {
      Syn& s = syn_[static_cast<size_t>(j)];
      for (int r = 0; r < reps; ++r)
        SendOne(s, stamps_[static_cast<size_t>(topo_.post[static_cast<size_t>(j)])], t);
      row.push_back(s.w);
    }
    return row;
  }

  double weight(size_t j) const { return syn_[j].w; }

 private:
  struct Syn {
    double w{0}, e{0};
    std::vector<double> c, s;  // index 1..m
    int64_t t_last{0};
    size_t next_stamp{0};  // read index into the PC's stamp list (stamps before it are <= t_last)
  };

  void Advance(Syn& s, int64_t lag_ticks) const {
    const double delta = static_cast<double>(lag_ticks) * p_.h_ms;
    if (beta_ * delta > 20.0) {  // docs/model.md §5.4: exp(x < -20) = 0
      s.e = 0;
      std::fill(s.c.begin(), s.c.end(), 0.0);
      std::fill(s.s.begin(), s.s.end(), 0.0);
      return;
    }
    const double rho = std::exp(-beta_ * delta);
    s.e *= rho;
    for (int k = 1; k <= m_; ++k) {
      const double phi = 2.0 * k * beta_ * delta;
      const double ck = s.c[static_cast<size_t>(k)], sk = s.s[static_cast<size_t>(k)];
      s.c[static_cast<size_t>(k)] = rho * (ck * std::cos(phi) - sk * std::sin(phi));
      s.s[static_cast<size_t>(k)] = rho * (sk * std::cos(phi) + ck * std::sin(phi));
    }
  }

  double Activity(const Syn& s) const {
    double a = c_[0] * s.e;
    for (int k = 1; k <= m_; ++k) a += c_[static_cast<size_t>(k)] * s.c[static_cast<size_t>(k)];
    return f_ * a;
  }

  void SendOne(Syn& s, const std::vector<int64_t>& stamps, int64_t t) const {
    // Stamps are sorted; a read index per synapse visits each (t_last, t] window once.
    if (s.t_last > 0) s.w = RefClip(s.w + p_.a_plus, p_.w_min_nS, p_.w_max_nS);
    while (s.next_stamp < stamps.size() && stamps[s.next_stamp] <= s.t_last) ++s.next_stamp;
    for (; s.next_stamp < stamps.size() && stamps[s.next_stamp] <= t; ++s.next_stamp) {
      const int64_t tau = stamps[s.next_stamp];
      Advance(s, tau - s.t_last);
      s.t_last = tau;
      s.w = RefClip(s.w - p_.a_minus * Activity(s), p_.w_min_nS, p_.w_max_nS);
    }
    Advance(s, t - s.t_last);
    s.t_last = t;
    s.e += 1.0;
    for (int k = 1; k <= m_; ++k) s.c[static_cast<size_t>(k)] += 1.0;
  }

  PfPcParams p_;
  CsrTopology topo_;
  int m_;
  double beta_, f_;
  std::vector<double> c_;
  std::vector<Syn> syn_;
  std::vector<std::vector<int64_t>> stamps_;
};

/// stdp_cos_synapse + the VN teaching trace with its snapshot list.
class RefMfVn {
 public:
  RefMfVn(const MfVnParams& p, const CsrTopology& topo, int n_post, double w0)
      : p_(p), topo_(topo), vn_(static_cast<size_t>(n_post)) {
    syn_.resize(topo.post.size());
    for (auto& s : syn_) s.w = w0;
  }

  void RecordTeaching(int32_t post, int64_t tick) {
    Vn& v = vn_[static_cast<size_t>(post)];
    Advance(p_.n_v, p_.tau_v_ms, tick - v.t_last, v.pqr);
    v.t_last = tick;
    v.pqr[0] += 1.0;
    v.snapshots.push_back({tick, v.pqr[0], v.pqr[1], v.pqr[2]});
  }

  // K_post(t): the latest snapshot strictly earlier than t, advanced to t.
  double KPost(int32_t post, int64_t t) const {
    const Vn& v = vn_[static_cast<size_t>(post)];
    for (auto it = v.snapshots.rbegin(); it != v.snapshots.rend(); ++it) {
      if (it->tick < t) {
        double pqr[3] = {it->p, it->q, it->r};
        Advance(p_.n_v, p_.tau_v_ms, t - it->tick, pqr);
        return pqr[0];
      }
    }
    return 0.0;
  }

  std::vector<double> OnPreSpike(int32_t pre, int64_t t, int multiplicity) {
    const int reps = p_.counts_multiplicity ? multiplicity : 1;
    std::vector<double> row;
    for (int32_t j = topo_.row_begin[static_cast<size_t>(pre)];
         j < topo_.row_begin[static_cast<size_t>(pre) + 1]; ++j) {
      Syn& s = syn_[static_cast<size_t>(j)];
      const int32_t post = topo_.post[static_cast<size_t>(j)];
      for (int r = 0; r < reps; ++r) SendOne(s, post, t);
      row.push_back(s.w);
    }
    return row;
  }

  double weight(size_t j) const { return syn_[j].w; }

 private:
  struct Snapshot {
    int64_t tick;
    double p, q, r;
  };
  struct Vn {
    double pqr[3] = {0, 0, 0};
    int64_t t_last{-2};  // -1 ms
    std::vector<Snapshot> snapshots;
  };
  struct Syn {
    double w{0}, dw{0};
    double pqr[3] = {0, 0, 0};
    int64_t t_last{0};
    size_t next_snapshot{0};
  };

  void Advance(double n, double tau_ms, int64_t lag_ticks, double* pqr) const {
    const double delta = static_cast<double>(lag_ticks) * p_.h_ms;
    if (n * delta / tau_ms > 20.0) {
      pqr[0] = pqr[1] = pqr[2] = 0.0;
      return;
    }
    const double eps = std::exp(-n * delta / tau_ms);
    const double c = std::cos(1.5708 * delta / tau_ms), s = std::sin(1.5708 * delta / tau_ms);
    const double p = pqr[0], q = pqr[1], r = pqr[2];
    pqr[0] = eps * (p * c * c + q * s * s - 2 * r * c * s);
    pqr[1] = eps * (q * c * c + p * s * s + 2 * r * c * s);
    pqr[2] = eps * (r * (c * c - s * s) + (p - q) * c * s);
  }

  void SendOne(Syn& s, int32_t post, int64_t t) {
    s.w = RefClip(s.w + s.dw, p_.w_min_nS, p_.w_max_nS);
    if (p_.mfvn_pre_side_ltd) {
      const std::vector<Snapshot>& snaps = vn_[static_cast<size_t>(post)].snapshots;
      while (s.next_snapshot < snaps.size() && snaps[s.next_snapshot].tick <= s.t_last)
        ++s.next_snapshot;
      for (; s.next_snapshot < snaps.size() && snaps[s.next_snapshot].tick <= t;
           ++s.next_snapshot) {
        const Snapshot& snap = snaps[s.next_snapshot];
        Advance(p_.n_s, p_.tau_s_ms, snap.tick - s.t_last, s.pqr);
        s.t_last = snap.tick;
        s.w = RefClip(s.w - p_.a_minus * s.pqr[0], p_.w_min_nS, p_.w_max_nS);
      }
    }
    Advance(p_.n_s, p_.tau_s_ms, t - s.t_last, s.pqr);
    s.pqr[0] += 1.0;
    s.dw = p_.a_plus - p_.a_minus * KPost(post, t);
    s.t_last = t;
  }

  MfVnParams p_;
  CsrTopology topo_;
  std::vector<Syn> syn_;
  std::vector<Vn> vn_;
};

}  // namespace vorloop::brain::testing
