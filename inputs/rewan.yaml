# Rewan Sandstone: the case study of Tsang, Clark & Karlovsek (2023), Rock Mech Rock Eng.
# SI units (Pa, m, s, kg); angles in degrees. Schema: fjcal/config.py.
# Values marked "fjcal choice" are not given in the paper.
name: rewan
seed: 20230607                 # fjcal choice; every random choice derives from it

packing:
  width: 0.054                 # m, W: fjcal choice, the paper gives no width
  height: 0.108                # m, H: Table 3, H/W = 2
  resolution: 20               # R = min(W,H)/D_avg: Table 3 (Eq 1, R >= 20)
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

micro:                         # Table 5, calibrated micro-properties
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
  step_strain: 1.1e-8          # strain per step at the quasi-static rate: Sect. 3.2, Eq 4 (after Zhang & Wong 2014)
  timestep_factor: 0.5         # dt = factor * t_crit: fjcal choice (PFC sets t_crit itself); measured on
                               # the R = 20 specimen: unloaded undamped runs stable up to 1.0, UCS at
                               # 1.1e-8 alike (within scatter) for 0.19-0.76, strength biased low from 0.8
  damping: 0.7                 # Cundall local damping: fjcal choice (paper gives none)
  platen_modulus_factor: 1.15  # wall E_c / material E_c: Sect. 3.2 ("~10 to 20 % higher")
  post_peak_drop: 0.2          # stop 20 % below peak: fjcal choice
  triaxial_post_peak_drop: 0.1 # confined stages stop 10 % below peak (only the peak enters the fit;
                               # at sigma3 = 8 MPa the 10 -> 20 % drop took 17 % of the stage's steps)
  max_strain: 0.05             # fail if no peak by 5 % axial strain: fjcal choice
  sample_every: 200            # steps between time-series samples: fjcal choice
  triaxial_stages: 5           # n >= 5 confined tests: Table 1
  sigma3_max_ratio: 0.25       # sigma_3max = 25 % of sigma_c: Table 1
  servo_tolerance: 0.01        # relative confining-stress tolerance: fjcal choice
  fast_factor: 1.0             # triaxial stages: platen speed / the quasi-static one until the first cracks (the fast
                               # start, doc/formulation.md Sect. 4.3): fjcal choice, 1 = off; 4 saves 6-7 % of a stage
  fast_crack_fraction: 0.001   # the fast start ends once this share of the flat-joint elements has broken: fjcal choice

calibration:
  tolerance: 0.03              # 3 % acceptance tolerance: Sect. 5.1 (here on the mean of the packings)
  method: bisect               # bisection search method (BSM): Sect. 4.1
  max_iterations: 12           # per micro-macro pair and pass: fjcal choice
  outer_iterations: 4          # phi_b outer loop passes: fjcal choice (Sect. 4.2, Fig. 8)
  initial_ten: 1.0e6           # Pa, the "arbitrarily low" sigma_b,m for the first c_b/sigma_b pair: Sect. 4.2
  replicates: 7                # fjcal beyond the paper (which fits one packing): every evaluation runs on the
                               # same 7 packings (seeds seed .. seed + 6) and their mean is calibrated. Why 7: at
                               # R = 20 the packing-to-packing sd/mean is E 0.9 %, nu 6.6 %, sigma_c 7.5 %,
                               # |sigma_t| 7.2 % (10 packings, bench/nu_scatter.py, bench/README.md), so the mean
                               # of N has SE = sd/sqrt(N): N = 7 puts every SE below the 3 % tolerance (N = 3:
                               # about 4 %, flagged noise-limited). At the calibrated micro-properties the
                               # scatter is larger: the cold run (README) ended with SE nu 2.6 %, |sigma_t|
                               # 3.4 %, sigma_c 3.3 %, ratio 5.7 % (N = 9 for 3 % on the strengths). Cost: 7x
                               # one packing; spread it over ranks (mpiexec -n 7 or more), or run
                               # --replicates 3 and quote the standard errors
  verify_replicates: 3         # held-out check at the end: the result on 3 packings never used (seeds
                               # seed + 1000 + j), mean, sd and error of every property: the figures to quote
  levels:                      # coarse to fine, each level from the previous one's result (a cold run at R = 20
                               # from the paper's iteration-1 values did not converge in 4 passes, ~2 h; with
                               # these levels a cold run on 2 ranks converged in 38 + 18 evaluations, ~2.5 h)
    - resolution: 10           # level 1: the quick preset's specimen and rate, on one packing (minutes a pass)
      step_strain: 1.0e-7
      tolerance: 0.05
      replicates: 1
      sample_every: 100        # ~700 samples to the peak at this rate (200 would give ~350)
      triaxial_post_peak_drop: 0.2  # at 1e-7 a 10 % stop risks a pre-peak dip taken for the peak
    - resolution: 20           # level 2: the case itself (Table 3, Eq 4, Sect. 5.1), on `replicates` packings
      step_strain: 1.1e-8
      tolerance: 0.03

parallel:
  ranks_per_test: 1            # MPI ranks per lab test (one LAMMPS decomposed over them): fjcal choice;
                               # K > 1 under mpiexec -n N (N a multiple of K) for big specimens
