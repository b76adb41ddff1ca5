within TwoMassDrive;
block Plant "Two-mass system with a non-inertial elastic shaft, per unit (Eq. 1-3 of the MNEKF article)"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Mechanical time constant of the motor side (motor plus half the shaft)";
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203
    "Mechanical time constant of the load side (working machine plus half the shaft)";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Time constant of the shaft elasticity (assumed value, see the package documentation)";
  input Types.PerUnit me "Electromagnetic torque of the motor";
  input Types.PerUnit mL "Load torque of the working machine";
  output Types.PerUnit w1(start = 0, fixed = true) "Motor speed";
  output Types.PerUnit w2(start = 0, fixed = true) "Load speed";
  output Types.PerUnit ms(start = 0, fixed = true) "Shaft (torsional) torque";
equation
  T1*der(w1) = me - ms;
  T2*der(w2) = ms - mL;
  Tc*der(ms) = w1 - w2;
  annotation (Documentation(info = "<html>
<p>The per-unit two-mass model with a non-inertial elastic shaft (Eq. 1&ndash;3 of
Wr&oacute;bel et al., Energies 2026, 19, 28):</p>
<pre>
  T1 &middot; dw1/dt = me - ms
  T2 &middot; dw2/dt = ms - mL
  Tc &middot; dms/dt = w1 - w2
</pre>
<p>Assumptions: half of the shaft inertia is lumped into each side, the mechanical parameters
are constant while the equations are integrated (T2 may be changed between integration steps),
the shaft is the only, homogeneous and linear, elastic element, and there is no friction.</p>
<p>The undamped resonant frequency of the shaft is
&omega;<sub>r</sub> = sqrt((T1 + T2)/(T1&middot;T2&middot;Tc)), 61.6 rad/s for
T1 = T2 = 0.203 s and Tc = 0.0026 s; it falls towards sqrt(1/(T1&middot;Tc)) = 43.5 rad/s as T2
grows.</p>
</html>"));
end Plant;
