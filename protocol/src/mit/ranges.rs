//! MIT-mode scaling ranges per actuator model.

use crate::error::ProtocolError;

/// The symmetric ranges the 16/12-bit MIT fields are scaled to: position ±`p_max_rad`,
/// velocity ±`v_max_rad_s`, torque ±`t_max_nm`, kp `0..=kp_max`, kd `0..=kd_max`.
/// They must match the motor's firmware setting, or every value is scaled wrongly.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct MitRanges {
    /// Position range ±`p_max_rad`, rad.
    pub p_max_rad: f32,
    /// Velocity range ±`v_max_rad_s`, rad/s.
    pub v_max_rad_s: f32,
    /// Torque range ±`t_max_nm`, N·m.
    pub t_max_nm: f32,
    /// Largest kp, N·m/rad (kp spans `0..=kp_max`).
    pub kp_max: f32,
    /// Largest kd, N·m·s/rad (kd spans `0..=kd_max`).
    pub kd_max: f32,
}

/// Preset table: name, P, V, T, KP, KD.
///
/// Sources:
/// - `ak80-6-v1`, `ak80-6-v1.1`: the working parameters of DFKI's mini-cheetah-tmotor-python-can
///   driver for CubeMars AK80-6 firmware V1.0 (P ±95.5, V ±45, T ±18) and V1.1 (P ±12.5, V ±22.5, T ±12).
/// - `ak80-6-v2`, `ak80-9`, `ak10-9`, `ak70-10`: CubeMars AK-series manual MIT-mode limits, as also
///   tabulated by TMotorCANControl (AK80-6: V ±76, T ±12; AK80-9: V ±50, T ±18; AK10-9: V ±50,
///   T ±65; AK70-10: V ±50, T ±25; all P ±12.5).
/// - `damiao-j4310`: Damiao J4310-2EC defaults PMAX 12.5, VMAX 30, TMAX 10 (Damiao / Seeed wiki table).
/// - `damiao-j3507` … `damiao-j10010`: the defaults of the damiao-motor package (1.0.6)'s
///   motor table. They are only defaults of the motor's PMAX/VMAX/TMAX registers, which can be
///   rewritten, and other tables differ for some models (J4340 VMAX 8, J6006 TMAX 12): check
///   the motor's registers.
/// - KP 0–500 and KD 0–5 for all of them (the Mini Cheetah defaults these drives kept).
const PRESETS: [(&str, MitRanges); 14] = [
    ("ak80-6-v1", ranges(95.5, 45.0, 18.0)),
    ("ak80-6-v1.1", ranges(12.5, 22.5, 12.0)),
    ("ak80-6-v2", ranges(12.5, 76.0, 12.0)),
    ("ak80-9", ranges(12.5, 50.0, 18.0)),
    ("ak10-9", ranges(12.5, 50.0, 65.0)),
    ("ak70-10", ranges(12.5, 50.0, 25.0)),
    ("damiao-j4310", ranges(12.5, 30.0, 10.0)),
    ("damiao-j3507", ranges(12.566, 50.0, 5.0)),
    ("damiao-j4310p", ranges(12.5, 50.0, 10.0)),
    ("damiao-j4340", ranges(12.5, 10.0, 28.0)),
    ("damiao-j6006", ranges(12.5, 45.0, 20.0)),
    ("damiao-j8006", ranges(12.5, 45.0, 40.0)),
    ("damiao-j8009", ranges(12.5, 45.0, 54.0)),
    ("damiao-j10010", ranges(12.5, 20.0, 200.0)),
];

const fn preset_names() -> [&'static str; PRESETS.len()] {
    let mut names = [""; PRESETS.len()];
    let mut i = 0;
    while i < PRESETS.len() {
        names[i] = PRESETS[i].0;
        i += 1;
    }
    names
}

const fn ranges(p_max_rad: f32, v_max_rad_s: f32, t_max_nm: f32) -> MitRanges {
    MitRanges {
        p_max_rad,
        v_max_rad_s,
        t_max_nm,
        kp_max: 500.0,
        kd_max: 5.0,
    }
}

impl MitRanges {
    /// The preset names, in table order.
    pub const PRESET_NAMES: &'static [&'static str] = &preset_names();

    /// The ranges of a named actuator (case-insensitive, see [`MitRanges::PRESET_NAMES`]).
    pub fn preset(name: &str) -> Result<Self, ProtocolError> {
        PRESETS
            .iter()
            .find(|(preset, _)| preset.eq_ignore_ascii_case(name))
            .map(|(_, ranges)| *ranges)
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "MIT range preset",
                value: name.to_owned(),
                expected: Self::PRESET_NAMES.join(", "),
            })
    }

    /// These ranges with the torque range replaced by ±`t_max_nm` (an actuator whose firmware
    /// scales the torque field differently, or a geared joint).
    pub fn with_torque_max(self, t_max_nm: f32) -> Result<Self, ProtocolError> {
        Self::custom(
            self.p_max_rad,
            self.v_max_rad_s,
            t_max_nm,
            self.kp_max,
            self.kd_max,
        )
    }

    /// Custom ranges; every limit must be finite and positive.
    pub fn custom(
        p_max_rad: f32,
        v_max_rad_s: f32,
        t_max_nm: f32,
        kp_max: f32,
        kd_max: f32,
    ) -> Result<Self, ProtocolError> {
        for (field, value) in [
            ("p_max_rad", p_max_rad),
            ("v_max_rad_s", v_max_rad_s),
            ("t_max_nm", t_max_nm),
            ("kp_max", kp_max),
            ("kd_max", kd_max),
        ] {
            if !value.is_finite() {
                return Err(ProtocolError::NotFinite { field, value });
            }
            if value <= 0.0 {
                return Err(ProtocolError::ValueOutOfRange {
                    field,
                    value: f64::from(value),
                    range: "> 0",
                });
            }
        }
        Ok(MitRanges {
            p_max_rad,
            v_max_rad_s,
            t_max_nm,
            kp_max,
            kd_max,
        })
    }
}
