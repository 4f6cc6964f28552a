<?xml version="1.0" encoding="UTF-8"?>
<!-- The bouncing ball of me_ball_fmu3.c (me_ball_model.h): the master's FMI 3.0 Model Exchange test fixture. -->
<fmiModelDescription fmiVersion="3.0" modelName="MeBall3" instantiationToken="{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
                     generationTool="hydroarm tests">
  <ModelExchange modelIdentifier="MeBall3" needsCompletedIntegratorStep="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="999" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="h" valueReference="0" causality="output" variability="continuous" initial="exact" start="1" unit="m" description="height"/>
    <Float64 name="der(h)" valueReference="1" causality="local" variability="continuous" initial="calculated" derivative="0" unit="m/s"/>
    <Float64 name="v" valueReference="2" causality="output" variability="continuous" initial="exact" start="0" unit="m/s" description="upward speed"/>
    <Float64 name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated" derivative="2" unit="m/s2"/>
    <Float64 name="g" valueReference="4" causality="parameter" variability="fixed" start="9.81" unit="m/s2"/>
    <Float64 name="e" valueReference="5" causality="parameter" variability="tunable" start="0.7" description="restitution"/>
    <Float64 name="a_in" valueReference="6" causality="input" variability="continuous" start="0" unit="m/s2" description="added upward acceleration"/>
    <Float64 name="t_kick" valueReference="7" causality="parameter" variability="fixed" start="0" unit="s" description="time event (0: none)"/>
    <Float64 name="dv" valueReference="8" causality="parameter" variability="fixed" start="0" unit="m/s" description="speed added at t_kick"/>
    <Float64 name="bounces" valueReference="9" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="t_step_event" valueReference="10" causality="parameter" variability="fixed" start="0" unit="s" description="step event from this time on (0: none)"/>
    <Float64 name="step_events" valueReference="11" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="kicks" valueReference="12" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="z" valueReference="13" causality="local" variability="continuous" initial="calculated" description="event indicator h / 1 m"/>
    <Float64 name="t_fail" valueReference="14" causality="parameter" variability="fixed" start="0" unit="s" description="derivatives refused from this time on (0: never)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="0"/>
    <Output valueReference="2"/>
    <Output valueReference="9"/>
    <Output valueReference="11"/>
    <Output valueReference="12"/>
    <ContinuousStateDerivative valueReference="1"/>
    <ContinuousStateDerivative valueReference="3"/>
    <InitialUnknown valueReference="1"/>
    <InitialUnknown valueReference="3"/>
    <EventIndicator valueReference="13"/>
  </ModelStructure>
</fmiModelDescription>
