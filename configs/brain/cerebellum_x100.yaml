# The cerebellum of configs/brain/cerebellum.yaml scaled 100x for the scale benchmark (docs/brain.md
# "Scale"): every population 100x larger, the window projections keep their geometry (each MF
# still feeds 20 GrC, each GoC 80), and the two all-to-all projections become fixed_indegree with
# the in-degree of the default network (each PC receives 2000 PFs drawn from 200000 GrC, each VN
# 100 MFs drawn from 10000), so synapses grow linearly.
simulation:
  h_ms: 0.5             # neural grid step (docs/model.md §1.1)
  steps_per_window: 20  # 10 ms synchronisation period (docs/model.md §1.2)
  substeps: 1           # membrane steps per grid step of the cubic-V_inf scheme (docs/model.md §3.6)
  threads: 1            # step-loop threads; bit-identical results for any count (docs/brain.md)
  seed: 1               # master seed: connectivity and Poisson streams derive from it

populations:
  - {name: MF, model: parrot, size: 10000}
  - name: GoC
    model: iaf_cond_alpha   # docs/model.md §3.2 (PyNN IF_cond_alpha after unit conversion)
    size: 10000
    params: {C_m_pF: 2.0, g_L_nS: 0.02, E_L_mV: -70.0, V_th_mV: -40.0, V_reset_mV: -70.0,
             t_ref_ms: 1.0, E_ex_mV: 0.0, E_in_mV: -75.0, tau_ex_ms: 0.5, tau_in_ms: 2.0,
             V_init_mV: -65.0}
  - name: GrC
    model: iaf_cond_alpha
    size: 200000
    params: {C_m_pF: 2.0, g_L_nS: 0.02, E_L_mV: -70.0, V_th_mV: -40.0, V_reset_mV: -70.0,
             t_ref_ms: 1.0, E_ex_mV: 0.0, E_in_mV: -75.0, tau_ex_ms: 0.5, tau_in_ms: 2.0,
             V_init_mV: -65.0}
  - name: PC
    model: iaf_cond_exp_cs  # docs/model.md §3.3, native NEST units; channel 3 = complex spike (E_cs, tau_cs)
    size: 20000
    params: {C_m_pF: 0.314, g_L_nS: 0.012, E_L_mV: -70.0, V_th_mV: -52.0, V_reset_mV: -70.0,
             t_ref_ms: 1.0, E_ex_mV: 0.0, E_in_mV: -75.0, E_3_mV: 0.0, tau_ex_ms: 0.85,
             tau_in_ms: 5.45, tau_3_ms: 0.85, V_init_mV: -70.0}
  - name: VN
    model: iaf_cond_exp_cos # docs/model.md §3.4, native NEST units; channel 3 = teaching signal (E_ts, tau_ts)
    size: 20000
    params: {C_m_pF: 0.002, g_L_nS: 0.0002, E_L_mV: -70.0, V_th_mV: -40.0, V_reset_mV: -70.5,
             t_ref_ms: 1.0, E_ex_mV: 0.0, E_in_mV: -80.0, E_3_mV: 0.0, tau_ex_ms: 0.5,
             tau_in_ms: 7.0, tau_3_ms: 0.85, V_init_mV: -70.0}
  - {name: IO, model: parrot, size: 20000}

projections:   # docs/model.md §4.1 (NEST weights)
  - {name: mf_goc, pre: MF, post: GoC, connect: one_to_one, receptor: excitatory,
     weight_nS: 0.6, delay_ms: 1.0}                                          # P1
  - name: mf_grc                                                             # P2
    pre: MF
    post: GrC
    connect: mf_window
    window: {block: 20, flank: 40, connect_mf0_to_grc: false}
    receptor: excitatory
    weight_uniform_nS: [0.48, 0.72]
    delay_uniform_ms: [1.0, 10.0]
  - name: goc_grc                                                            # P3
    pre: GoC
    post: GrC
    connect: goc_window
    window: {block: 20, flank: 40}
    receptor: inhibitory   # the script's negative weights: |w| into the inhibitory channel
    weight_uniform_nS: [0.16, 0.24]
    delay_uniform_ms: [1.0, 10.0]
  - {name: pf_pc, pre: GrC, post: PC, connect: fixed_indegree, indegree: 2000,
     receptor: excitatory, weight_nS: 0.005, delay_ms: 1.0, plasticity: pf_pc}                    # P4
  - {name: io_pc, pre: IO, post: PC, connect: one_to_one, receptor: port3,
     weight_nS: 0.0, delay_ms: 1.0}                                          # P5 (w_cf_pc; paper 0.005)
  - {name: mf_vn, pre: MF, post: VN, connect: fixed_indegree, indegree: 100,
     receptor: excitatory, weight_nS: 0.001, delay_ms: 1.0, plasticity: mf_vn}                    # P6
  - {name: pc_vn, pre: PC, post: VN, connect: one_to_one, receptor: inhibitory,
     weight_nS: 0.02, delay_ms: 1.0}                                         # P7
  - {name: pc_vn_teaching, pre: PC, post: VN, connect: one_to_one, receptor: port3,
     weight_nS: 0.0, delay_ms: 1.0}                                          # P8

plasticity:    # docs/model.md §5.1 / 5.2 (module defaults)
  pf_pc: {exponent: 10, peak_ms: 100.0, a_plus: 1.4e-5, a_minus: 8.0e-5, w_min_nS: 0.0,
          w_max_nS: 0.010, counts_multiplicity: false, emulate_luts: false}
  mf_vn: {n_s: 2.0, tau_s_ms: 5.0, n_v: 2.0, tau_v_ms: 10.0, a_plus: 9.0e-7, a_minus: 1.0e-5,
          w_min_nS: 0.0005, w_max_nS: 0.007, mfvn_pre_side_ltd: true, counts_multiplicity: false,
          emulate_luts: false}

devices:
  poisson:     # docs/model.md §4.1 E1/E2, 6.5: generator -> relay parrot (relay_delay) -> target
    - {name: mf, target: MF, relay_delay_ms: 0.5, delay_ms: 1.0}
    - {name: cf, target: IO, relay_delay_ms: 0.5, delay_ms: 20.0}
  readouts:    # docs/model.md §6.4 population-rate devices, weight = k_rate * 5000 pA (k_rate 0.2 -> 1000 pA)
    - {name: r_ag, source: VN, from: 0, to: 10000, k_rate: 0.2, tau_rise_ms: 10.0, tau_fall_ms: 20.0,
       C_m_pF: 1000.0, delay_ms: 0.5}
    - {name: r_an, source: VN, from: 10000, to: 20000, k_rate: 0.2, tau_rise_ms: 10.0,
       tau_fall_ms: 20.0, C_m_pF: 1000.0, delay_ms: 0.5}
