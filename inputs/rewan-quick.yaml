# Rewan Sandstone, QUICK preset for CI and the README's main command.
# Same material as inputs/rewan.yaml (Tsang, Clark & Karlovsek 2023, Tables 3-5); SI units, degrees.
# Lines marked QUICK depart from the paper on purpose, trading accuracy for run time; results from
# this preset are a smoke test of the pipeline, not a reproduction of the paper's numbers.
# Values marked "fjcal choice" are not given in the paper.
name: rewan-quick
seed: 20230607                 # fjcal choice; every random choice derives from it

packing:
  width: 0.054                 # m, W: fjcal choice, the paper gives no width
  height: 0.108                # m, H: Table 3, H/W = 2
  resolution: 10               # QUICK: R = 10, not the paper's R = 20 (Table 3): ~4x fewer particles
  d_ratio: 2.0                 # D_max/D_min: Table 3 (after Sharrock et al. 2009); uniform diameters, Eqs 2-3
  density: 2650.0              # kg/m^3 grain density: fjcal choice, the paper gives none (quartz)
  sigma0: 1.0e5                # Pa, initial mean packing stress sigma_0 = 100 kPa: Table 3
  sigma0_tol: 0.01             # relative tolerance on sigma_0: fjcal choice (Sect. 3.1 gives no value)
  bcn: 10.0                    # average bond coordination number B_CN: Table 3
  gap_ratio: 0.18              # installation gap ratio g_i/D_avg: Table 3 (initial guess while matching bcn)
  nr: 2                        # flat-joint radial elements N_r: Table 3
  rmul: 0.58                   # contact radius multiplier lambda: Table 3
  slit_fraction: 0.0           # slit contact proportion F_s: Table 3
  gapped_fraction: 0.0         # gapped contact proportion F_g: Table 3
  gap0_mean: 0.0               # m, no gapped contacts (F_g = 0)
  gap0_sd: 0.0                 # m
  pack_modulus: 1.0e9          # Pa, frictionless packing contacts: fjcal choice
  cloud_porosity: 0.08         # initial cloud porosity: fjcal choice (grain-scaling step 1, Sect. 3.1)

micro:                         # Table 5, calibrated micro-properties (calibrated at R = 20; here the start point)
  emod: 10.20e9                # Pa, bond contact modulus E_c = 10.20 GPa: Table 5
  kratio: 2.84                 # bond normal-shear stiffness ratio k_n/k_s: Table 5
  ten: 4.47e6                  # Pa, bond mean tensile strength sigma_b,m = 4.47 MPa: Table 5
  coh: 14.28e6                 # Pa, bond mean cohesion c_b,m = 14.28 MPa: Table 5 (c_b/sigma_b = 3.19)
  fa: 42.97                    # deg, bond friction angle phi_b: Table 5
  phi_g: 27.8                  # deg, grain friction angle phi_g = phi_j: Table 5 (mu = tan 27.8 = 0.527, printed 0.53)
  strength_cov: 0.0            # bond strength coefficient of variation sigma_cov: Table 5

targets:                       # Table 4 target values
  E: 9.70e9                    # Pa, Young's modulus 9.70 GPa: Table 4 (already 80 % of lab value)
  nu: 0.190                    # Poisson's ratio: Table 4
  sigma_t: 3.00e6              # Pa, |sigma_t| = 3.00 MPa: Table 4 (already 80 % of lab value)
  sigma_c: 32.40e6             # Pa, sigma_c = 32.40 MPa: Table 4 (already 80 % of lab value); ratio 10.80
  phi: 54.70                   # deg, internal friction angle (Hoek-Brown fit): Table 4
  phi_j: 27.8                  # deg, discontinuity friction angle: Table 4 (fixes phi_g)
  lab_values: false            # Table 4 values are already downgraded (footnote a, after Martin et al. 2011)
  reduction: 0.8               # the 80 % downgrade; only applied when lab_values is true

loading:
  step_strain: 1.0e-7          # QUICK: ~9x the paper's quasi-static 1.1e-8 (Eq 4), a deliberate speed
                               # trade-off: at R = 10 sigma_c reads ~17 % higher at 1e-6 than at 1e-7, so
                               # faster rates are not used even here
  timestep_factor: 0.5         # dt = factor * t_crit: fjcal choice (PFC sets t_crit itself); measured on
                               # the R = 20 specimen: unloaded undamped runs stable up to 1.0, UCS at
                               # 1.1e-8 alike (within scatter) for 0.19-0.76, strength biased low from 0.8
  damping: 0.7                 # Cundall local damping: fjcal choice (paper gives none)
  platen_modulus_factor: 1.15  # wall E_c / material E_c: Sect. 3.2 ("~10 to 20 % higher")
  post_peak_drop: 0.2          # stop 20 % below peak: fjcal choice
  triaxial_post_peak_drop: 0.2 # at this fast rate a 10 % stop risks a pre-peak dip taken for the peak
  max_strain: 0.05             # fail if no peak by 5 % axial strain: fjcal choice
  sample_every: 100            # steps between samples (~700 samples to the peak at this rate)
  triaxial_stages: 3           # QUICK: 3 confined tests, not the paper's n >= 5 (Table 1); coarser HB fit
  sigma3_max_ratio: 0.25       # sigma_3max = 25 % of sigma_c: Table 1
  servo_tolerance: 0.01        # relative confining-stress tolerance: fjcal choice

calibration:
  tolerance: 0.05              # QUICK: 5 %, not the paper's 3 % (Sect. 5.1): fewer iterations per pair
  method: secant               # QUICK: secant on the ratios (fjcal beyond the paper; rewan.yaml keeps the
                               # paper's bisection): phi responds weakly to phi_b, which bisection chases slowly
  max_iterations: 6            # QUICK: cap per pair and pass (rewan.yaml: 12); may stop before tolerance
  outer_iterations: 4          # phi_b outer passes (Sect. 4.2, Fig. 8), as rewan.yaml
  initial_ten: 1.0e6           # Pa, the "arbitrarily low" sigma_b,m for the first c_b/sigma_b pair: Sect. 4.2
  replicates: 1                # QUICK: one packing (rewan.yaml: 7). Two would double the run time and their
                               # standard error, from one degree of freedom, is too rough to steer the
                               # noise-aware acceptance; at R = 10 the packing scatter (sd/mean E 3.6 %, nu 10 %, sigma_c 21 % over 6 packings)
                               # exceeds what N = 2 can resolve at 5 % anyway. The held-out check below says
                               # what the one-packing result is worth on other packings
  verify_replicates: 3         # held-out check: the result on 3 packings never used (seeds seed + 1000 + j);
                               # about one evaluation's time per packing at this size, the sd needs >= 2
