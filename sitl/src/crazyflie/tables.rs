//! The log variables and parameters a simulated Crazyflie serves: a subset of the firmware's,
//! with its names, types and flags (bitcraze/crazyflie-firmware: `pm_stm32f4.c` `pm`,
//! `radiolink.c` `radio`, `stabilizer.c` `stateEstimate` and the `stabilizer` parameters,
//! `supervisor.c` `supervisor.info` and `stabilizer.stop`, `commander.c`, `estimator_kalman.c`,
//! `crtp_localization_service.c` `locSrv`, `version.vtpl` `firmware`), and each table's CRC
//! computed as `logInit`/`paramLogicInit` do: a CRC-32 chained over every entry, group
//! entries included (`[u32 previous crc][type byte][name]`).

use std::sync::OnceLock;

use skein_link::crtp::{PARAM_FLAG_CORE, PARAM_FLAG_EXTENDED, PARAM_FLAG_READ_ONLY, TocItem, Value, ValueType};

use super::CrazyflieSim;

/// `LOG_CORE` / `PARAM_CORE`: stable across firmware versions (part of the CRC's type byte).
const CORE: u8 = 0x20;
/// `LOG_GROUP | LOG_START` (and the same for parameters).
const GROUP_START: u8 = 0x81;
/// `LOG_GROUP | LOG_STOP`.
const GROUP_STOP: u8 = 0x80;

/// What a log variable is read from.
#[derive(Debug, Clone, Copy)]
pub struct LogInputs<'a> {
    /// The drone.
    pub cf: &'a CrazyflieSim,
    /// What its radio measured of the last packet (-dBm, as `radio.rssi`).
    pub rssi: u8,
    /// A packet arrived within the radio's activity timeout (1 s).
    pub connected: bool,
}

/// One log variable.
#[derive(Debug, Clone, Copy)]
pub struct LogVar {
    /// Group.
    pub group: &'static str,
    /// Name.
    pub name: &'static str,
    /// Type on board.
    pub ty: ValueType,
    /// `LOG_ADD_CORE`.
    pub core: bool,
    /// Its value now.
    pub read: fn(&LogInputs<'_>) -> Value,
}

/// One parameter.
#[derive(Debug, Clone, Copy)]
pub struct ParamDef {
    /// Group.
    pub group: &'static str,
    /// Name.
    pub name: &'static str,
    /// Type.
    pub ty: ValueType,
    /// `PARAM_CORE`.
    pub core: bool,
    /// `PARAM_RONLY`.
    pub read_only: bool,
    /// `PARAM_PERSISTENT` (sent as `PARAM_EXTENDED`, extended type 1).
    pub persistent: bool,
    /// Value at boot.
    pub default: f64,
}

#[allow(clippy::cast_possible_truncation)] // f64 state to the firmware's f32 variables
fn f32v(v: f64) -> Value {
    Value::F32(v as f32)
}

/// The log variables, in TOC order.
pub const LOG_VARS: [LogVar; 16] = [
    LogVar { group: "pm", name: "vbat", ty: ValueType::F32, core: true, read: |i| f32v(i.cf.battery_v()) },
    LogVar {
        group: "pm",
        name: "vbatMV",
        ty: ValueType::U16,
        core: false,
        // as the firmware's (uint16_t)(v * 1000)
        read: |i| Value::U16((i.cf.battery_v() * 1000.0) as u16),
    },
    LogVar { group: "pm", name: "state", ty: ValueType::I8, core: true, read: |i| Value::I8(i.cf.pm_state().code()) },
    LogVar { group: "radio", name: "rssi", ty: ValueType::U8, core: true, read: |i| Value::U8(i.rssi) },
    LogVar {
        group: "radio",
        name: "isConnected",
        ty: ValueType::U8,
        core: true,
        read: |i| Value::U8(u8::from(i.connected)),
    },
    LogVar {
        group: "stateEstimate",
        name: "x",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.pos_world.x),
    },
    LogVar {
        group: "stateEstimate",
        name: "y",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.pos_world.y),
    },
    LogVar {
        group: "stateEstimate",
        name: "z",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.pos_world.z),
    },
    LogVar {
        group: "stateEstimate",
        name: "vx",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.vel_world.x),
    },
    LogVar {
        group: "stateEstimate",
        name: "vy",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.vel_world.y),
    },
    LogVar {
        group: "stateEstimate",
        name: "vz",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.vel_world.z),
    },
    LogVar {
        group: "stateEstimate",
        name: "roll",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.rpy_rad.x.to_degrees()),
    },
    // "legacy CF2 body coordinate system, where pitch is inverted"
    LogVar {
        group: "stateEstimate",
        name: "pitch",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(-i.cf.state.rpy_rad.y.to_degrees()),
    },
    LogVar {
        group: "stateEstimate",
        name: "yaw",
        ty: ValueType::F32,
        core: true,
        read: |i| f32v(i.cf.state.rpy_rad.z.to_degrees()),
    },
    LogVar {
        group: "supervisor",
        name: "info",
        ty: ValueType::U16,
        core: false,
        read: |i| Value::U16(i.cf.info_bitfield()),
    },
    LogVar {
        group: "supervisor",
        name: "accNorm",
        ty: ValueType::F32,
        core: false,
        read: |_| Value::F32(1.0), // the SITL has no accelerometer: at rest, 1 g
    },
];

const fn param(group: &'static str, name: &'static str, ty: ValueType, default: f64) -> ParamDef {
    ParamDef { group, name, ty, core: true, read_only: false, persistent: false, default }
}

/// The parameters, in TOC order.
pub const PARAMS: [ParamDef; 13] = [
    param("commander", "enHighLevel", ValueType::U8, 0.0),
    // `estimatorType` and `controllerType` read back what runs: complementary (1), PID (1).
    param("stabilizer", "estimator", ValueType::U8, 1.0),
    param("stabilizer", "controller", ValueType::U8, 1.0),
    param("stabilizer", "stop", ValueType::U8, 0.0),
    param("kalman", "resetEstimation", ValueType::U8, 0.0),
    param("locSrv", "extPosStdDev", ValueType::F32, 0.01),
    param("locSrv", "extQuatStdDev", ValueType::F32, 4.5e-3),
    ParamDef { persistent: true, ..param("pm", "lowVoltage", ValueType::F32, super::power::LOW_VOLTAGE_V) },
    ParamDef {
        persistent: true,
        ..param("pm", "criticalLowVoltage", ValueType::F32, super::power::CRITICAL_LOW_VOLTAGE_V)
    },
    ParamDef { core: false, persistent: true, ..param("supervisor", "tmblChckEn", ValueType::U8, 1.0) },
    ParamDef { read_only: true, ..param("firmware", "revision0", ValueType::U32, 0.0) },
    ParamDef { read_only: true, ..param("firmware", "revision1", ValueType::U16, 0.0) },
    ParamDef { read_only: true, ..param("firmware", "modified", ValueType::U8, 0.0) },
];

impl ParamDef {
    /// The type byte as the firmware stores it (and sends it in its TOC).
    pub fn type_byte(&self) -> u8 {
        let mut b = self.ty.param_code();
        for (on, flag) in [
            (self.core, PARAM_FLAG_CORE),
            (self.read_only, PARAM_FLAG_READ_ONLY),
            (self.persistent, PARAM_FLAG_EXTENDED),
        ] {
            if on {
                b |= flag;
            }
        }
        b
    }

    /// `group.name`.
    pub fn full_name(&self) -> String {
        format!("{}.{}", self.group, self.name)
    }
}

/// A table as served: its items and CRC.
#[derive(Debug)]
pub struct Table {
    /// The items, by id.
    pub items: Vec<TocItem>,
    /// The firmware's CRC.
    pub crc: u32,
}

/// The log TOC.
pub fn log_table() -> &'static Table {
    static TABLE: OnceLock<Table> = OnceLock::new();
    TABLE.get_or_init(|| {
        let entries: Vec<_> =
            LOG_VARS.iter().map(|v| (v.group, v.name, v.ty.log_code().unwrap_or(0), v.core)).collect();
        table(&entries, false)
    })
}

/// The parameter TOC.
pub fn param_table() -> &'static Table {
    static TABLE: OnceLock<Table> = OnceLock::new();
    TABLE.get_or_init(|| {
        let entries: Vec<_> = PARAMS.iter().map(|p| (p.group, p.name, p.type_byte(), false)).collect();
        table(&entries, true)
    })
}

/// Items and CRC of `(group, name, type byte, core)` entries in order; the wire's type byte is
/// the whole byte for parameters, the type code alone for log variables (`logGetType`).
fn table(entries: &[(&str, &str, u8, bool)], whole_byte: bool) -> Table {
    let mut crc = 0u32;
    let mut chain = |ty: u8, name: &str| {
        let mut buf = crc.to_le_bytes().to_vec();
        buf.push(ty);
        buf.extend_from_slice(name.as_bytes());
        crc = crc32(&buf);
    };
    let mut items = Vec::with_capacity(entries.len());
    let mut group: Option<&str> = None;
    for (i, &(g, name, ty, core)) in entries.iter().enumerate() {
        if group != Some(g) {
            if let Some(prev) = group {
                chain(GROUP_STOP, &format!("stop_{prev}"));
            }
            chain(GROUP_START, g);
            group = Some(g);
        }
        chain(if core { ty | CORE } else { ty }, name);
        let id = u16::try_from(i).unwrap_or(u16::MAX);
        items.push(TocItem {
            id,
            type_code: if whole_byte { ty } else { ty & 0x0F },
            group: g.into(),
            name: name.into(),
        });
    }
    if let Some(prev) = group {
        chain(GROUP_STOP, &format!("stop_{prev}"));
    }
    Table { items, crc }
}

/// CRC-32 (IEEE: reflected polynomial 0xEDB88320, initial and final value 0xFFFFFFFF), as
/// `crc32CalculateBuffer` (`crc32.c`, check value 0xCBF43926).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_link::crtp::{Toc, TocKind};

    #[test]
    fn crc32_is_the_standard_one() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn tables_are_valid_tocs_with_the_firmwares_names() {
        let log = Toc::new(TocKind::Log, log_table().crc, log_table().items.clone()).unwrap();
        for name in ["pm.vbat", "pm.state", "supervisor.info", "radio.rssi", "stateEstimate.x", "stateEstimate.vz"] {
            assert!(log.find(name).is_some(), "{name}");
        }
        assert_eq!(log.find("pm.state").map(|i| i.type_code), Some(4), "int8_t");
        let params = Toc::new(TocKind::Param, param_table().crc, param_table().items.clone()).unwrap();
        let est = params.find("stabilizer.estimator").unwrap();
        assert_eq!(est.type_code, 0x28, "uint8_t | core");
        assert!(params.find("firmware.modified").unwrap().read_only());
        assert_eq!(params.find("pm.lowVoltage").unwrap().type_code, 0x06 | 0x20 | 0x10);
        assert_ne!(log_table().crc, param_table().crc);
    }

    #[test]
    fn the_crc_covers_names_types_and_groups() {
        let a = table(&[("pm", "vbat", 7, true)], false).crc;
        assert_ne!(a, table(&[("pm", "vbat", 7, false)], false).crc, "the core flag counts");
        assert_ne!(a, table(&[("pm", "vbaT", 7, true)], false).crc);
        assert_ne!(a, table(&[("pn", "vbat", 7, true)], false).crc);
        let two = table(&[("a", "x", 1, false), ("b", "x", 1, false)], false);
        assert_eq!((two.items[1].id, two.items[1].group.as_str()), (1, "b"));
    }
}
