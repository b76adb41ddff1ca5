within TwoMassDrive;
block PIController "PI speed controller on the motor speed, set for the drive as a rigid body"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Motor-side time constant used in the design";
  parameter Types.TimeConstant T2Design(min = 1e-6) = 0.203
    "Load-side time constant used in the design (nominal T2N)";
  parameter Types.AngularFrequency omega0(min = 1e-3) = 15
    "Target natural frequency of the rigid-body closed loop";
  parameter Types.DampingRatio xi(min = 1e-3) = 0.8
    "Target damping ratio of the rigid-body closed loop";
  parameter Types.PerUnit meMax(min = 1e-6) = 3
    "Limit of the electromagnetic torque, symmetric";
  parameter Types.Gain KP = 2*xi*omega0*(T1 + T2Design) "Proportional gain";
  parameter Types.TimeConstant TI = 2*xi/omega0 "Integral time";
  input Types.PerUnit wRef "Speed reference for the motor speed";
  input Types.PerUnit w1 "Motor speed (measured)";
  output Types.PerUnit me "Electromagnetic torque command, limited to +/- meMax";
  Types.PerUnit meDemand "Torque command before the limiter";
  Real xI(start = 0, fixed = true, unit = "s") "Integral of the speed error";
equation
  meDemand = KP*(wRef - w1 + xI/TI);
  me = min(max(meDemand, -meMax), meMax);
  der(xI) = if abs(meDemand) < meMax then wRef - w1 else 0;
  annotation (Documentation(info = "<html>
<p>A speed controller of another design than <a href=\"modelica://TwoMassDrive.StateController\">StateController</a>:
a PI controller on the motor speed alone, as many drives have, set for the drive taken as a
rigid body of inertia T1 + T2Design:</p>
<pre>
  me* = KP&middot;(wRef - w1 + (1/TI)&middot;&int;(wRef - w1)dt),   me = min(max(me*, -meMax), meMax)
  (T1 + T2) s^2 + KP s + KP/TI = (T1 + T2)(s^2 + 2&xi;&omega;0 s + &omega;0^2):
  KP = 2&xi;&omega;0 (T1 + T2Design),   TI = 2&xi;/&omega;0
</pre>
<p>The integral stops while the command is limited (clamping anti-windup). With the default
&omega;0 = 15 rad/s and &xi; = 0.8 the loop is well below the shaft's resonance (about 60 rad/s),
which it leaves undamped. The same design as the PI drive of the project's independent
simulator (<code>tests/synthetic.py</code>).</p>
</html>"));
end PIController;
