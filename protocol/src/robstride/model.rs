//! The drive models and their operation-control ranges.

use std::fmt;

use crate::error::ProtocolError;
use crate::mit::MitRanges;

/// A RobStride or CyberGear model, named as in `[drive] model = "rs-03"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Model {
    /// RobStride RS00.
    Rs00,
    /// RobStride RS01.
    Rs01,
    /// RobStride RS02.
    Rs02,
    /// RobStride RS03.
    Rs03,
    /// RobStride RS04.
    Rs04,
    /// RobStride RS05.
    Rs05,
    /// RobStride RS06.
    Rs06,
    /// RobStride EL05.
    El05,
    /// Xiaomi CyberGear (its private protocol is RobStride's, with fewer types and parameters).
    CyberGear,
}

/// Name, model, V (rad/s), τ (N·m), Kp max, Kd max; position ±4π for all. From the type-1 /
/// type-2 tables of the RobStride manuals of 2026-04-28 and the CyberGear manual.
const TABLE: [(&str, Model, f32, f32, f32, f32); 9] = [
    ("rs-00", Model::Rs00, 33.0, 14.0, 500.0, 5.0),
    ("rs-01", Model::Rs01, 44.0, 17.0, 500.0, 5.0),
    ("rs-02", Model::Rs02, 44.0, 17.0, 500.0, 5.0),
    ("rs-03", Model::Rs03, 20.0, 60.0, 5000.0, 100.0),
    ("rs-04", Model::Rs04, 15.0, 120.0, 5000.0, 100.0),
    ("rs-05", Model::Rs05, 50.0, 5.5, 500.0, 5.0),
    ("rs-06", Model::Rs06, 50.0, 36.0, 5000.0, 100.0),
    ("el-05", Model::El05, 50.0, 6.0, 500.0, 5.0),
    ("cybergear", Model::CyberGear, 30.0, 12.0, 500.0, 5.0),
];

/// The position range, ±4π rad, of every model.
pub const P_MAX_RAD: f32 = 4.0 * std::f32::consts::PI;

impl Model {
    /// Every model, in table order.
    pub const ALL: [Model; 9] = [
        Model::Rs00,
        Model::Rs01,
        Model::Rs02,
        Model::Rs03,
        Model::Rs04,
        Model::Rs05,
        Model::Rs06,
        Model::El05,
        Model::CyberGear,
    ];

    fn row(self) -> &'static (&'static str, Model, f32, f32, f32, f32) {
        TABLE.iter().find(|row| row.1 == self).unwrap_or(&TABLE[0])
    }

    /// The model's name (`rs-03`, `el-05`, `cybergear`).
    pub fn name(self) -> &'static str {
        self.row().0
    }

    /// The model of a name (case-insensitive; `rs03` and `rs-03` alike).
    pub fn from_name(name: &str) -> Result<Self, ProtocolError> {
        let plain = |s: &str| s.replace('-', "").to_ascii_lowercase();
        TABLE
            .iter()
            .find(|row| plain(row.0) == plain(name))
            .map(|row| row.1)
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "RobStride model",
                value: name.to_owned(),
                expected: TABLE.map(|row| row.0).join(", "),
            })
    }

    /// The ranges operation-control and feedback frames are scaled to.
    pub fn ranges(self) -> MitRanges {
        let &(_, _, v, t, kp, kd) = self.row();
        MitRanges {
            p_max_rad: P_MAX_RAD,
            v_max_rad_s: v,
            t_max_nm: t,
            kp_max: kp,
            kd_max: kd,
        }
    }

    /// True for the CyberGear, which lacks save (type 22 sets its baud rate), the CAN timeout
    /// parameter and run mode 5.
    pub fn is_cybergear(self) -> bool {
        self == Model::CyberGear
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_ranges() {
        for model in Model::ALL {
            assert_eq!(Model::from_name(model.name()).unwrap(), model);
        }
        assert_eq!(Model::from_name("RS03").unwrap(), Model::Rs03);
        let r = Model::Rs03.ranges();
        assert_eq!(
            (r.v_max_rad_s, r.t_max_nm, r.kp_max, r.kd_max),
            (20.0, 60.0, 5000.0, 100.0)
        );
        assert_eq!(Model::Rs05.ranges().t_max_nm, 5.5);
        assert!(
            Model::from_name("rs-07")
                .unwrap_err()
                .to_string()
                .contains("rs-07")
        );
    }
}
