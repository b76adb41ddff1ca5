within TwoMassDrive;
model AdaptiveDrive "Two-mass drive under the adaptive state controller: the estimator's T2, load speed, shaft and load torque as inputs"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Motor-side time constant, plant and controller design";
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203
    "True load-side time constant of the plant (the quantity the estimator identifies)";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Shaft time constant, plant and controller design (assumed value)";
  parameter Types.TimeConstant T2N(min = 1e-6) = 0.203
    "Nominal load-side time constant, the unit of the bounds on the identified T2";
  parameter Types.AngularFrequency omega0(min = 1e-3) = 40
    "Target closed-loop resonant frequency";
  parameter Types.DampingRatio xi(min = 1e-3) = 0.7 "Target closed-loop damping ratio";
  parameter Types.PerUnit meMax(min = 1e-6) = 3 "Limit of the electromagnetic torque";
  input Types.PerUnit wRef "Speed reference";
  input Types.PerUnit mL "Load torque acting on the plant";
  input Types.TimeConstant T2Hat(start = 0.203) "Identified load-side time constant";
  input Types.PerUnit w2Hat "Estimated load speed";
  input Types.PerUnit msHat "Estimated shaft torque";
  input Types.PerUnit mLHat "Estimated load torque";
  output Types.PerUnit w1 "Motor speed";
  output Types.PerUnit w2 "Load speed";
  output Types.PerUnit ms "Shaft (torsional) torque";
  output Types.PerUnit me "Electromagnetic torque";
  output Types.TimeConstant T2Design "The T2 the controller's gains are placed for";
  Plant plant(T1 = T1, T2 = T2, Tc = Tc) "Two-mass mechanical system";
  AdaptiveStateController controller(
    T1 = T1,
    Tc = Tc,
    T2N = T2N,
    omega0 = omega0,
    xi = xi,
    meMax = meMax) "Adaptive speed controller";
equation
  controller.wRef = wRef;
  controller.w1 = plant.w1;
  controller.w2 = w2Hat;
  controller.ms = msHat;
  controller.mL = mLHat;
  controller.T2Hat = T2Hat;
  plant.me = controller.me;
  plant.mL = mL;
  w1 = plant.w1;
  w2 = plant.w2;
  ms = plant.ms;
  me = controller.me;
  T2Design = controller.T2Design;
  annotation (
    experiment(StartTime = 0, StopTime = 6, Interval = 0.005),
    Documentation(info = "<html>
<p>The <a href=\"modelica://TwoMassDrive.Plant\">Plant</a> in closed loop with the
<a href=\"modelica://TwoMassDrive.AdaptiveStateController\">AdaptiveStateController</a>, which
measures the motor speed w1 and takes the load speed, the shaft torque, the load torque and the
identified T2 from an estimator (Figure 7 of the MNEKF article). Closing it with an estimator
FMU in an FMI master (outputs w1 and me to the estimator, its estimates back to
<code>T2Hat</code>, <code>w2Hat</code>, <code>msHat</code>, <code>mLHat</code>) gives the
adaptive drive of the article's Section 6. Inside one FMU the controller acts continuously on
inputs held over each communication step; the project's own study (scenarios/adaptive.yaml)
couples the separate plant and controller FMUs instead, a controller sampled every 5 ms.</p>
</html>"));
end AdaptiveDrive;
