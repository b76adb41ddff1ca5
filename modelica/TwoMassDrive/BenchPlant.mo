within TwoMassDrive;
block BenchPlant "Two-mass system as a real bench has it: a current loop, motor friction, shaft backlash and torque ripple, each off by default"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Mechanical time constant of the motor side (motor plus half the shaft)";
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203
    "Mechanical time constant of the load side (working machine plus half the shaft)";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Time constant of the shaft elasticity (assumed value, see the package documentation)";
  parameter Types.TimeConstant Tq(min = 0) = 0
    "Time constant of the current loop: the torque follows the command through a first-order lag (0: none)";
  parameter Types.PerUnit Fc(min = 0) = 0 "Coulomb friction on the motor side";
  parameter Real Fv(min = 0, unit = "1") = 0 "Viscous friction on the motor side (pu of torque per pu of speed)";
  parameter Types.PerUnit wFriction(min = 1e-9) = 1e-3
    "Speed over which the Coulomb friction changes sign (a smooth sign, tanh(w1/wFriction))";
  parameter Real phi_b(min = 0, unit = "1") = 0
    "Backlash in the shaft: half the dead zone of its twist, in pu of the twist at rated torque (Tc)";
  parameter Real backlashSmoothing(min = 0, unit = "1") = 0.1
    "Width of the dead zone's corners, a fraction of phi_b (a smooth dead zone the integrator can step)";
  parameter Types.PerUnit ripple(min = 0) = 0 "Amplitude of the torque ripple";
  parameter Real ripple_harmonic(min = 0, unit = "1") = 6 "Ripple periods per revolution of the motor";
  parameter Real speed_base_rpm(min = 1e-9, unit = "1/min") = 1500
    "Speed of 1 pu, for the motor angle (revolutions per minute)";
  input Types.PerUnit me "Electromagnetic torque commanded";
  input Types.PerUnit mL "Load torque of the working machine";
  output Types.PerUnit w1(start = 0, fixed = true) "Motor speed";
  output Types.PerUnit w2(start = 0, fixed = true) "Load speed";
  output Types.PerUnit ms "Shaft (torsional) torque";
  output Real phi1(start = 0, fixed = true, unit = "rad") "Motor angle";
  output Types.PerUnit meApplied "Electromagnetic torque the motor produces: the command through the current loop, with the ripple";
  Real twist(start = 0, fixed = true, unit = "s") "Twist of the shaft, integral of w1 - w2 (pu s); Tc at rated torque";
  Types.PerUnit mq(start = 0, fixed = true) "Torque out of the current loop";
  Types.PerUnit mFriction "Friction torque on the motor side";
protected
  parameter Real gap(unit = "s") = phi_b*Tc "Half the dead zone of the twist";
  parameter Real corner(unit = "s") = backlashSmoothing*gap "Width of the dead zone's corners";
  parameter Real wBase(unit = "rad/s") = 2*3.141592653589793*speed_base_rpm/60 "Speed of 1 pu";
equation
  der(mq) = if Tq > 0 then (me - mq)/Tq else 0;
  meApplied = (if Tq > 0 then mq else me) + ripple*sin(ripple_harmonic*phi1);
  mFriction = Fc*tanh(w1/wFriction) + Fv*w1;
  T1*der(w1) = meApplied - ms - mFriction;
  T2*der(w2) = ms - mL;
  der(twist) = w1 - w2;
  Tc*ms = 0.5*((twist - gap) + sqrt((twist - gap)^2 + corner^2)) + 0.5*((twist + gap) - sqrt((twist + gap)^2 + corner^2));
  der(phi1) = wBase*w1;
  annotation (Documentation(info = "<html>
<p>The per-unit two-mass model of <a href=\"modelica://TwoMassDrive.Plant\">Plant</a> (Eq. 1&ndash;3
of Wr&oacute;bel et al., Energies 2026, 19, 28) with what a laboratory bench adds to it, each a
parameter whose default switches it off, so that with the defaults this block is
<code>Plant</code> (the same inputs, outputs and parameters; its extra outputs are the motor angle
and the torque produced):</p>
<pre>
  Tq &middot; dmq/dt = me - mq                         (current loop; with Tq = 0, mq is me)
  meApplied = mq + ripple &middot; sin(ripple_harmonic &middot; phi1)
  T1 &middot; dw1/dt = meApplied - ms - (Fc &middot; tanh(w1/wFriction) + Fv &middot; w1)
  T2 &middot; dw2/dt = ms - mL
  dtwist/dt = w1 - w2,   Tc &middot; ms = dz(twist)
  dphi1/dt = wBase &middot; w1,   wBase = 2 &pi; speed_base_rpm / 60
</pre>
<p><code>dz</code> is a dead zone of half width <code>gap = phi_b &middot; Tc</code> (the twist at
rated torque is Tc in these units) with rounded corners of width
<code>backlashSmoothing &middot; gap</code>:
dz(x) = &frac12;((x - g) + &radic;((x - g)&sup2; + c&sup2;)) + &frac12;((x + g) - &radic;((x + g)&sup2; + c&sup2;)).
Inside the gap the shaft transmits no torque; outside it the shaft is the linear spring of
<code>Plant</code>, shifted by the gap. With <code>phi_b = 0</code>, dz(x) = x exactly.</p>
<p>The twist rather than the shaft torque is the state, since the torque is not a function of
its own history across the gap. A change of <code>Tc</code> during a run therefore scales the
shaft torque at once (in <code>Plant</code> the torque is continuous and its rate changes).</p>
<p>The Coulomb friction's sign is smoothed over <code>wFriction</code> (1e-3 pu by default), so
that the fixed-step integrator of the FMU steps across zero speed; the ripple follows the motor
angle, <code>ripple_harmonic</code> periods a revolution (6 for a typical three-phase machine's
sixth harmonic).</p>
</html>"));
end BenchPlant;
