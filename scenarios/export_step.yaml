# A speed step under a constant load, identified by test4's MNEKF: the system of
# `cosim export-ssp` (an SSP has no signal sources, so its signals are constants; the
# estimator sees the plant's w1 without noise). Used by the export tests and benchmark.
#   cosim export-ssp scenarios/export_step.yaml -o results/export_step.ssp
name: export_step
description: "Speed step to 1 pu under a load of 0.5 pu, test4's MNEKF; exported as an SSP"
T2N: 0.203
step: 0.005
duration: 4.0
plant:
  fmu: ../fmus/TwoMassDrive.fmu
  parameters:
    T2: 2 T2N
signals:
  speed_reference: {type: constant, value: 1.0}
  load_torque: {type: constant, value: 0.5}
estimators:
  - name: MNEKF
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 0.5 T2N, 3.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
outputs:
  formats: [csv]
  figures: false
