# Rewan Sandstone, the paper's calibrated micro-properties as a runnable case (Tsang, Clark &
# Karlovsek 2023, Rock Mech Rock Eng): Table 3 packing, Table 5 micro-properties, the paper's
# quasi-static rate (Eq 4), targets of Table 4. SI units (Pa, m, s, kg); angles in degrees.
# Schema: fjcal/config.py. Values marked "fjcal choice" are not given in the paper.
#   fjcal pack inputs/rewan-table5.yaml --out runs/table5-spec
#   fjcal test ucs runs/table5-spec --micro inputs/rewan-table5.yaml --case inputs/rewan-table5.yaml --out runs/table5-ucs
#
# lambda (packing.rmul) is 1.0 here, not Table 3's 0.58: it is the reading under which Table 5
# reproduces Table 4. Measured with `mpiexec -n 2 python bench/forward_rewan.py --out runs/table5`
# (3 packings, seeds 20230607-09, R = 20, the paper's rate; mean +- sd, difference from Table 4):
#   lambda 1:    E 9.55 +- 0.06 GPa (-1.6 %), |sigma_t| 3.09 +- 0.15 MPa (+3.1 %), sigma_c 32.9 +- 2.3
#                MPa (+1.5 %), phi 56.9 +- 1.1 deg (+4.1 %); nu 0.243 +- 0.031 (+28 %, not lambda: below)
#   lambda 0.58: E 5.60 GPa (-42 %), |sigma_t| 1.77 MPa (-41 %), sigma_c 15.0 MPa (-54 %)
# Why 1.0:
# - In Itasca's flat-joint model the interface radius R = lambda min(R1, R2) is fixed in the first
#   cycle after installation, each element has area 2 R t / N_r and kn = E*/(R1 + R2) does not
#   depend on lambda (PFC 7 manual, flat-joint model, Eqs 2, 19, 29), so a joint's stiffness and
#   strength scale with lambda; fjcal follows that geometry (doc/bond_flatjoint.rst, doc/pfc.md).
# - At lambda = 0.58, Table 5 gives in fjcal E/E_c = 0.55 and |sigma_t|/sigma_b = 0.40 (means of 3
#   packings at R = 20) against the paper's 0.951 and 0.671 (about 1/0.58 apart), and an affine
#   bound of the joint network caps E at 0.60 E_c; at lambda = 1 the same 3 packings gave E 9.55
#   GPa and |sigma_t| 3.09 MPa against Table 4's 9.70 and 3.00 (bench/forward_rewan.py, README
#   "Reproducing Tsang et al. 2023"). The paper's runs behave as if lambda were effectively 1.
# - lambda = 1 is FISHTank's default (fjm_rmulVal, and PFC's fj_rmul) and Itasca's own 2D
#   flat-jointed example uses it (github siyuanxu/PFC-fishPKG,
#   ExampleProjects/MatGen-FlatJointed/mpParams.p2dat). fj_rmul "must be specified before cycling;
#   cannot be modified afterwards" (PFC 7 flat-joint property table). In PFC the
#   check is fj_radius / min(R1, R2) of a few contacts of the finished specimen.
# - Not explained by lambda: nu (0.24 here against 0.19), the non-affine relaxation of fjcal's
#   random packings (a PFC kn/ks does not carry over; doc/pfc.md Sect. 2.1). sigma_ci/sigma_c is
#   0.45 +- 0.02 here (lateral-strain response) against the paper's 0.46.
name: rewan-table5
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
  rmul: 1.0                    # lambda: 1.0, FISHTank's default, not Table 3's 0.58 (see the header)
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

calibration:
  tolerance: 0.03              # 3 % acceptance tolerance: Sect. 5.1
  method: bisect               # bisection search method (BSM): Sect. 4.1
  max_iterations: 12           # per micro-macro pair and pass: fjcal choice
  outer_iterations: 4          # phi_b outer loop passes: fjcal choice (Sect. 4.2, Fig. 8)
  initial_ten: 1.0e6           # Pa, the "arbitrarily low" sigma_b,m for the first c_b/sigma_b pair: Sect. 4.2
