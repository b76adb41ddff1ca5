# NOT A SETTING FOR IDENTIFICATION: the paper's claims over the settings it does not state.
# The claims map: the paper's estimator configurations (tests 1-4, Tables 1 and 3; Table 5's
# n = 2 ... 6) on one plant run per case (paper/claims_base.yaml), over what the paper leaves
# open: the true T2, the filters' R, P0 and Q of 1/T2, Q of the load torque, the evaluation
# window (the run's duration), the reversal period of the reference and the load steps.
# Every claim's verdict is computed from the runs (cosim/studies/claims.py). The 72 cases of
# claims72.yaml are among these (P0[4] = 0.003, Q[4] = 1e-8, Q[3] = 1e-5, period 3 s, the first
# load steps).
#   cosim claims                # this study, its map and the searches -> results/claims/
name: claims
description: "Where the paper's claims hold over the settings it does not state"
base: paper/claims_base.yaml
axes:
  plant.parameters.T2: [0.5 T2N, 1 T2N, 1.5 T2N, 2 T2N, 3 T2N, 4 T2N, 5 T2N, 6.5 T2N]
  estimators[*].filter.R: [0.1, 1.0e-2, 1.0e-3, 1.0e-5]
  estimators[*].filter.P0[4]: [0.003, 0.3, 25]
  estimators[*].filter.Q[4]: [1.0e-8, 1.0e-6]
  estimators[*].filter.Q[3]: [1.0e-5, 1.0e-3]
  duration: [3.0, 6.0, 12.0]
  signals.speed_reference.period: [3.0, 6.0]
  signals.load_torque.steps:
    - [[1.0, 0.5], [4.0, 0.8], [7.0, 0.3], [10.0, 0.6]]
    - [[2.0, 0.3], [8.0, 0.9]]
report: claims
