within TwoMassDrive;
model Drive "Closed-loop two-mass drive: plant with a true T2 and a state controller designed for T2Design"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Motor-side time constant, plant and controller design";
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203
    "True load-side time constant of the plant (the quantity the estimators identify)";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Shaft time constant, plant and controller design (assumed value)";
  parameter Types.TimeConstant T2Design(min = 1e-6) = 0.203
    "Load-side time constant the controller is designed for (T2N)";
  parameter Types.AngularFrequency omega0(min = 1e-3) = 40
    "Target closed-loop resonant frequency";
  parameter Types.DampingRatio xi(min = 1e-3) = 0.7 "Target closed-loop damping ratio";
  parameter Types.PerUnit meMax(min = 1e-6) = 3 "Limit of the electromagnetic torque";
  input Types.PerUnit wRef "Speed reference";
  input Types.PerUnit mL "Load torque";
  output Types.PerUnit w1 "Motor speed";
  output Types.PerUnit w2 "Load speed";
  output Types.PerUnit ms "Shaft (torsional) torque";
  output Types.PerUnit me "Electromagnetic torque";
  Plant plant(T1 = T1, T2 = T2, Tc = Tc) "Two-mass mechanical system";
  StateController controller(
    T1 = T1,
    T2Design = T2Design,
    Tc = Tc,
    omega0 = omega0,
    xi = xi,
    meMax = meMax) "Speed controller";
equation
  controller.wRef = wRef;
  controller.w1 = plant.w1;
  controller.w2 = plant.w2;
  controller.ms = plant.ms;
  plant.me = controller.me;
  plant.mL = mL;
  w1 = plant.w1;
  w2 = plant.w2;
  ms = plant.ms;
  me = controller.me;
  annotation (
    experiment(StartTime = 0, StopTime = 10, Interval = 0.005),
    Documentation(info = "<html>
<p>The <a href=\"modelica://TwoMassDrive.Plant\">Plant</a> in closed loop with the
<a href=\"modelica://TwoMassDrive.StateController\">StateController</a>, which measures w1, w2
and ms. The plant's true load time constant <code>T2</code> and the controller's design value
<code>T2Design</code> are separate parameters: the controller is tuned for the nominal
T2N = 0.203 s while the plant may have any T2, which is what an online estimator must find.
Both may be changed during a simulation (the gains follow T2Design).</p>
<p>This is the model exported as the co-simulation FMU <code>fmus/TwoMassDrive.fmu</code>; the
names of its inputs (wRef, mL), outputs (w1, w2, ms, me) and parameters are the FMU's variable
names.</p>
</html>"));
end Drive;
