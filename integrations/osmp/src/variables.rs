//! The OSMP FMU's variables and its `modelDescription.xml` (FMI 2.0, OSMP
//! 1.5.0): the SensorView input and TrafficUpdate output as OSMP notional
//! binary variables (`.base.lo`, `.base.hi`, `.size` integers with the
//! `net.pmsf.osmp` annotation), the parameters and a few scalar outputs.

use std::fmt::Write as _;

use crate::instance::OSI_VERSION;

/// The FMU's model identifier: its shared object is
/// `binaries/linux64/mrldm_osmp.so`.
pub const MODEL_IDENTIFIER: &str = "mrldm_osmp";
/// The OSMP version the FMU follows.
pub const OSMP_VERSION: &str = "1.5.0";
/// The GUID an importer passes to `fmi2Instantiate`: this build's.
pub const GUID: &str = concat!("{mrldm-osmp-", env!("CARGO_PKG_VERSION"), "-osi-3.8.0-vars-1}");

/// Value references, by name.
#[allow(missing_docs)]
pub mod vr {
    pub const SENSOR_VIEW_LO: u32 = 0;
    pub const SENSOR_VIEW_HI: u32 = 1;
    pub const SENSOR_VIEW_SIZE: u32 = 2;
    pub const TRAFFIC_UPDATE_LO: u32 = 3;
    pub const TRAFFIC_UPDATE_HI: u32 = 4;
    pub const TRAFFIC_UPDATE_SIZE: u32 = 5;
    pub const SEED: u32 = 6;
    pub const PROFILE: u32 = 7;
    pub const DECISION: u32 = 8;
    pub const STATUS: u32 = 9;
    pub const ACCELERATION: u32 = 10;
    pub const STEP_TIME: u32 = 11;
    pub const CONFIG: u32 = 12;
    pub const DRIVEN_IDS: u32 = 13;
    pub const RAMP_LANE_ID: u32 = 14;
}

/// One scalar variable of the model description.
struct Var {
    name: &'static str,
    vr: u32,
    causality: &'static str,
    variability: &'static str,
    /// `Integer`, `Real` or `String`, with its start (empty: none).
    kind: &'static str,
    start: &'static str,
    description: &'static str,
    /// The notional binary variable and role it belongs to.
    binary: Option<(&'static str, &'static str, &'static str)>,
}

const VARS: &[Var] = &[
    binary("OSMPSensorViewIn", "base.lo", vr::SENSOR_VIEW_LO, "input", "SensorView"),
    binary("OSMPSensorViewIn", "base.hi", vr::SENSOR_VIEW_HI, "input", "SensorView"),
    binary("OSMPSensorViewIn", "size", vr::SENSOR_VIEW_SIZE, "input", "SensorView"),
    binary("OSMPTrafficUpdateOut", "base.lo", vr::TRAFFIC_UPDATE_LO, "output", "TrafficUpdate"),
    binary("OSMPTrafficUpdateOut", "base.hi", vr::TRAFFIC_UPDATE_HI, "output", "TrafficUpdate"),
    binary("OSMPTrafficUpdateOut", "size", vr::TRAFFIC_UPDATE_SIZE, "output", "TrafficUpdate"),
    Var {
        name: "seed",
        vr: vr::SEED,
        causality: "parameter",
        variability: "fixed",
        kind: "Integer",
        start: "0",
        description: "The model's seed (as mrldm serve's --seed).",
        binary: None,
    },
    Var {
        name: "profile",
        vr: vr::PROFILE,
        causality: "parameter",
        variability: "fixed",
        kind: "Integer",
        start: "0",
        description: "The driven vehicles' driver profile: its index in the configuration.",
        binary: None,
    },
    Var {
        name: "config",
        vr: vr::CONFIG,
        causality: "parameter",
        variability: "fixed",
        kind: "String",
        start: "",
        description: "Driver profiles (a service configuration file): absolute, or relative to the FMU's resources; empty: resources/mrldm.toml.",
        binary: None,
    },
    Var {
        name: "driven_ids",
        vr: vr::DRIVEN_IDS,
        causality: "parameter",
        variability: "fixed",
        kind: "String",
        start: "",
        description: "OSI ids of the vehicles this instance drives, comma-separated; empty: the SensorView's host vehicle.",
        binary: None,
    },
    Var {
        name: "ramp_lane_id",
        vr: vr::RAMP_LANE_ID,
        causality: "parameter",
        variability: "fixed",
        kind: "String",
        start: "",
        description: "The OSI id of the ramp lane when several lanes are on-ramps or entry lanes; empty: the one.",
        binary: None,
    },
    Var {
        name: "decision",
        vr: vr::DECISION,
        causality: "output",
        variability: "discrete",
        kind: "Integer",
        start: "0",
        description: "The first driven vehicle's lag decision: 0 none, 1 yield behind, 2 yield ahead, 3 block, 4 do nothing.",
        binary: None,
    },
    Var {
        name: "status",
        vr: vr::STATUS,
        causality: "output",
        variability: "discrete",
        kind: "Integer",
        start: "-1",
        description: "The first driven vehicle's agent status (the wire's codes, 0 ok); -1 when it was not answered.",
        binary: None,
    },
    Var {
        name: "acceleration",
        vr: vr::ACCELERATION,
        causality: "output",
        variability: "discrete",
        kind: "Real",
        start: "0",
        description: "The first driven vehicle's acceleration over the step, m/s2.",
        binary: None,
    },
    Var {
        name: "step_time",
        vr: vr::STEP_TIME,
        causality: "output",
        variability: "discrete",
        kind: "Real",
        start: "0",
        description: "Wall time of the last fmi2DoStep, s (decoding and encoding included).",
        binary: None,
    },
];

const fn binary(
    prefix: &'static str,
    role: &'static str,
    vr: u32,
    causality: &'static str,
    message: &'static str,
) -> Var {
    Var {
        name: "",
        vr,
        causality,
        variability: "discrete",
        kind: "Integer",
        start: "0",
        description: "",
        binary: Some((prefix, role, message)),
    }
}

fn mime(message: &str) -> String {
    let (a, b, c) = OSI_VERSION;
    format!("application/x-open-simulation-interface; type={message}; version={a}.{b}.{c}")
}

/// `modelDescription.xml`.
pub fn model_description() -> String {
    let (a, b, c) = OSI_VERSION;
    let osmp = r#"<Tool name="net.pmsf.osmp" xmlns:osmp="http://xsd.pmsf.net/OSISensorModelPackaging">"#;
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="mrldm_osmp" guid="{GUID}" description="MR-LDM lag vehicles as an OSI traffic-participant model: SensorView in, TrafficUpdate out" version="{}" generationTool="mrldm-osmp-pack" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>"#
    );
    x.push_str("  <LogCategories>\n    <Category name=\"logStatusError\"/>\n    <Category name=\"logStatusWarning\"/>\n    <Category name=\"logEvents\"/>\n  </LogCategories>\n");
    x.push_str("  <DefaultExperiment startTime=\"0\" stepSize=\"0.1\"/>\n");
    let _ = writeln!(x, "  <VendorAnnotations>\n    {osmp}<osmp:osmp version=\"{OSMP_VERSION}\" osi-version=\"{a}.{b}.{c}\"/></Tool>\n  </VendorAnnotations>");
    x.push_str("  <ModelVariables>\n");
    for v in VARS {
        let name = match v.binary {
            Some((prefix, role, _)) => format!("{prefix}.{role}"),
            None => v.name.to_string(),
        };
        let initial = if v.causality == "output" { r#" initial="exact""# } else { "" };
        let description =
            if v.description.is_empty() { String::new() } else { format!(r#" description="{}""#, v.description) };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{name}" valueReference="{}" causality="{}" variability="{}"{initial}{description}>"#,
            v.vr, v.causality, v.variability
        );
        let _ = writeln!(x, r#"      <{} start="{}"/>"#, v.kind, v.start);
        if let Some((prefix, role, message)) = v.binary {
            let _ = writeln!(
                x,
                "      <Annotations>\n        {osmp}<osmp:osmp-binary-variable name=\"{prefix}\" role=\"{role}\" mime-type=\"{}\"/></Tool>\n      </Annotations>",
                mime(message)
            );
        }
        x.push_str("    </ScalarVariable>\n");
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    for (k, v) in VARS.iter().enumerate() {
        if v.causality == "output" {
            let _ = writeln!(x, r#"      <Unknown index="{}"/>"#, k + 1);
        }
    }
    // Every output starts exact: no initial unknowns.
    x.push_str("    </Outputs>\n  </ModelStructure>\n</fmiModelDescription>\n");
    x
}
