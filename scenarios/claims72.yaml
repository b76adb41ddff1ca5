# NOT A SETTING FOR IDENTIFICATION: the paper's claims over settings it does not state.
# The 72-case grid of the claims map's first look: the four estimator configurations of the
# paper's tests 1-4 on one plant run per case (paper/claims_base.yaml: zoh, Q = diag(1e-8,
# 1e-8, 1e-4, 1e-5, 1e-8), P0 = diag(1, 1, 1, 1, 0.003), gamma = 1e5, beta = 10, test 1's
# reference, load steps and noise), over the true T2, the evaluation window (the run's
# duration) and R. The full map is scenarios/claims.yaml.
#   cosim sweep scenarios/claims72.yaml
name: claims72
description: "The paper's claims over true T2 x window x R (72 cases)"
base: paper/claims_base.yaml
axes:
  plant.parameters.T2: [1 T2N, 1.5 T2N, 2 T2N, 3 T2N, 4 T2N, 5 T2N]
  duration: [3.0, 6.0, 12.0]
  estimators[*].filter.R: [0.1, 1.0e-2, 1.0e-3, 1.0e-5]
report: claims
