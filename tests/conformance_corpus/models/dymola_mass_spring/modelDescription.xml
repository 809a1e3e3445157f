<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="MassSpring"
  guid="{4b8c7f3e-2a61-4d0c-8e95-d1f0a6b3c274}"
  description="A mass on a spring, driven by a force"
  generationTool="Dymola Version 2023x Refresh 1 (64-bit), 2023-10-06"
  generationDateAndTime="2024-05-02T13:05:41Z"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="MassSpring"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true">
    <SourceFiles>
      <File
        name="cfmu.c"/>
      <File
        name="model.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit
      name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit
      name="m">
      <BaseUnit m="1"/>
      <DisplayUnit
        name="mm"
        factor="1000"/>
    </Unit>
    <Unit
      name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit
      name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit
      name="N">
      <BaseUnit kg="1" m="1" s="-2"/>
    </Unit>
    <Unit
      name="N/m">
      <BaseUnit kg="1" s="-2"/>
    </Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType
      name="Modelica.Blocks.Interfaces.RealInput">
      <Real/>
    </SimpleType>
    <SimpleType
      name="Modelica.Blocks.Interfaces.RealOutput">
      <Real/>
    </SimpleType>
    <SimpleType
      name="Modelica.Units.SI.Acceleration">
      <Real
        quantity="Acceleration"
        unit="m/s2"/>
    </SimpleType>
    <SimpleType
      name="Modelica.Units.SI.Mass">
      <Real
        quantity="Mass"
        unit="kg"
        min="0.0"/>
    </SimpleType>
    <SimpleType
      name="Modelica.Units.SI.Position">
      <Real
        quantity="Length"
        unit="m"/>
    </SimpleType>
    <SimpleType
      name="Modelica.Units.SI.TranslationalSpringConstant">
      <Real
        quantity="TranslationalSpringConstant"
        unit="N/m"/>
    </SimpleType>
    <SimpleType
      name="Modelica.Units.SI.Velocity">
      <Real
        quantity="Velocity"
        unit="m/s"/>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0.0"
    stopTime="1.0"
    tolerance="0.0001"/>
  <ModelVariables>
    <!-- Index for next variable = 1 -->
    <ScalarVariable
      name="f"
      valueReference="0"
      description="Force driving the mass [N]"
      causality="input">
      <Real
        declaredType="Modelica.Blocks.Interfaces.RealInput"
        start="0"/>
    </ScalarVariable>
    <!-- Index for next variable = 2 -->
    <ScalarVariable
      name="s"
      valueReference="1"
      description="Position of the mass [m]"
      causality="output">
      <Real
        declaredType="Modelica.Blocks.Interfaces.RealOutput"
        unit="m"/>
    </ScalarVariable>
    <!-- Index for next variable = 3 -->
    <ScalarVariable
      name="v"
      valueReference="2"
      description="Velocity of the mass [m/s]"
      causality="output">
      <Real
        declaredType="Modelica.Blocks.Interfaces.RealOutput"
        unit="m/s"/>
    </ScalarVariable>
    <!-- Index for next variable = 4 -->
    <ScalarVariable
      name="mass.m"
      valueReference="3"
      description="Mass of the sliding mass"
      causality="parameter"
      variability="fixed">
      <Real
        declaredType="Modelica.Units.SI.Mass"
        start="1"/>
    </ScalarVariable>
    <!-- Index for next variable = 5 -->
    <ScalarVariable
      name="mass.s"
      valueReference="1"
      description="Absolute position of center of component (s = flange_a.s + L/2 = flange_b.s - L/2)"
      initial="exact">
      <Real
        declaredType="Modelica.Units.SI.Position"
        displayUnit="mm"
        start="0.1"/>
    </ScalarVariable>
    <!-- Index for next variable = 6 -->
    <ScalarVariable
      name="der(mass.s)"
      valueReference="2"
      description="der(Absolute position of center of component (s = flange_a.s + L/2 = flange_b.s - L/2))">
      <Real
        unit="m/s"
        derivative="5"/>
    </ScalarVariable>
    <!-- Index for next variable = 7 -->
    <ScalarVariable
      name="mass.v"
      valueReference="2"
      description="Absolute velocity of component"
      initial="exact">
      <Real
        declaredType="Modelica.Units.SI.Velocity"
        start="0"/>
    </ScalarVariable>
    <!-- Index for next variable = 8 -->
    <ScalarVariable
      name="der(mass.v)"
      valueReference="4"
      description="der(Absolute velocity of component)">
      <Real
        unit="m/s2"
        derivative="7"/>
    </ScalarVariable>
    <!-- Index for next variable = 9 -->
    <ScalarVariable
      name="spring.c"
      valueReference="5"
      description="Spring constant"
      causality="parameter"
      variability="fixed">
      <Real
        declaredType="Modelica.Units.SI.TranslationalSpringConstant"
        start="100"
        min="0.0"/>
    </ScalarVariable>
    <!-- Index for next variable = 10 -->
    <ScalarVariable
      name="mass.a"
      valueReference="4"
      description="Absolute acceleration of component">
      <Real
        declaredType="Modelica.Units.SI.Acceleration"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"
        dependencies="5"
        dependenciesKind="fixed"/>
      <Unknown index="3"
        dependencies="7"
        dependenciesKind="fixed"/>
    </Outputs>
    <Derivatives>
      <Unknown index="6"
        dependencies="7"
        dependenciesKind="fixed"/>
      <Unknown index="8"
        dependencies="1 5"
        dependenciesKind="dependent fixed"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2"
        dependencies="5"
        dependenciesKind="dependent"/>
      <Unknown index="3"
        dependencies="7"
        dependenciesKind="dependent"/>
      <Unknown index="6"
        dependencies="7"
        dependenciesKind="dependent"/>
      <Unknown index="8"
        dependencies="1 4 5 9"
        dependenciesKind="dependent dependent dependent dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
