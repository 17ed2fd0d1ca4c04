# One neuron of each LIF model, each driven by its own stimulus parrot (inject spikes with
# --spikes; see docs/brain.md). Weights are the single-event weights of docs/model.md Appendix B.1.
simulation: {h_ms: 0.5, steps_per_window: 20, substeps: 1, seed: 1}
populations:
  - {name: stim_grc, model: parrot, size: 1}
  - {name: stim_pc, model: parrot, size: 1}
  - {name: stim_vn, model: parrot, size: 1}
  - {name: GrC, model: iaf_cond_alpha, size: 1, params: {V_init_mV: -70.0}}
  - {name: PC, model: iaf_cond_exp_cs, size: 1}
  - {name: VN, model: iaf_cond_exp_cos, size: 1}
projections:
  - {name: stim_grc, pre: stim_grc, post: GrC, connect: one_to_one, weight_nS: 0.6, delay_ms: 1.0}
  - {name: stim_pc, pre: stim_pc, post: PC, connect: one_to_one, weight_nS: 0.005, delay_ms: 1.0}
  - {name: stim_vn, pre: stim_vn, post: VN, connect: one_to_one, weight_nS: 0.001, delay_ms: 1.0}
