<?xml version="1.0" encoding="UTF-8"?>
<!-- The bouncing ball of me_ball_fmu.c: the master's Model Exchange test fixture. -->
<fmiModelDescription fmiVersion="2.0" modelName="MeBall" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
                     generationTool="hydroarm tests" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="MeBall" needsExecutionTool="false" completedIntegratorStepNotNeeded="false"
                 canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="output" variability="continuous" initial="exact" description="height">
      <Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="1" causality="local" variability="continuous" initial="calculated">
      <Real derivative="1" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="output" variability="continuous" initial="exact" description="upward speed">
      <Real start="0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated">
      <Real derivative="3" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Real start="9.81" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="tunable" initial="exact" description="restitution">
      <Real start="0.7" unit="1"/></ScalarVariable>
    <ScalarVariable name="a_in" valueReference="6" causality="input" variability="continuous" description="added upward acceleration">
      <Real start="0" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="t_kick" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="time event (0: none)">
      <Real start="0" unit="s"/></ScalarVariable>
    <ScalarVariable name="dv" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="speed added at t_kick">
      <Real start="0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="9" causality="output" variability="discrete" initial="exact">
      <Real start="0" unit="1"/></ScalarVariable>
    <ScalarVariable name="t_step_event" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="step event from this time on (0: none)">
      <Real start="0" unit="s"/></ScalarVariable>
    <ScalarVariable name="step_events" valueReference="11" causality="output" variability="discrete" initial="exact">
      <Real start="0" unit="1"/></ScalarVariable>
    <ScalarVariable name="kicks" valueReference="12" causality="output" variability="discrete" initial="exact">
      <Real start="0" unit="1"/></ScalarVariable>
    <ScalarVariable name="t_fail" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="derivatives refused from this time on (0: never)">
      <Real start="0" unit="s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="7"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="7"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
