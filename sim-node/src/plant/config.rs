//! Plant parameters, loaded from TOML (see `sim-node/plant.example.toml`) and validated.
//!
//! Every quantity is link side unless its name says `motor`: the gear ratio `N` reflects
//! motor angles (`θ = θ_motor/N`), inertias (`B = N²·J_m`) and torques (`τ_m = η·N·K_t·i_q`).
//! Friction coefficients are all link side: a motor-side Coulomb level of 1 N·m means the
//! rotor's friction, seen through the gear, costs 1 N·m at the link.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::contact::ContactConfig;
use super::departures::RippleConfig;
use super::disturbance::Disturbance;

use canjoint_dynamics::SingleJoint;
use canjoint_dynamics::small_file::SmallFileError;

use crate::config_file::read_config_file;

/// Standard gravity, m/s²: the payload's weight moment `m_p·g_n·l_p` loads the bearings even
/// when the joint turns in a horizontal plane (`joint.gravity_m_s2 = 0`).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// Largest temperature coefficient of K_t either way, 1/K: ten times a magnet's.
pub const MAX_KT_TEMPERATURE_COEFFICIENT_PER_K: f64 = 0.01;

/// A configuration that could not be read or makes no physical sense.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A value is out of its physical range; `key` is its TOML path, e.g. `joint.gear_ratio`.
    #[error("invalid {key} = {value}: {reason}")]
    Invalid {
        /// The TOML path of the value, e.g. `joint.gear_ratio` (`joints[1].gear_ratio` for
        /// [`super::Planar2Config`]), or the argument's name, e.g. `q_rad`, for a setter such
        /// as [`super::Plant::set_state`].
        key: String,
        /// The offending value as text.
        value: String,
        /// What the value must be instead, e.g. `must be a finite number > 0`.
        reason: String,
    },
    /// The TOML text is malformed, has an unknown key or a value of the wrong type.
    #[error("cannot parse plant configuration {origin}: {source}")]
    Parse {
        /// Where the text came from: the file path, or `<string>` for
        /// [`PlantConfig::from_toml_str`].
        origin: String,
        /// The TOML parser's error, with line and column.
        source: Box<toml::de::Error>,
    },
    /// The configuration file cannot be read.
    #[error("cannot read plant configuration {}: {source}", path.display())]
    Io {
        /// The path as given.
        path: PathBuf,
        /// The error from reading it (or why it was not read: not a regular file, too large).
        source: SmallFileError,
    },
}

/// The joint's mechanics: gear, link, payload, orientation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointConfig {
    /// Gear ratio `N` (motor turns per link turn), > 0. Default 50.
    pub gear_ratio: f64,
    /// Link inertia about the axis `J_l`, kg·m², ≥ 0. Default 0.05.
    pub link_inertia_kg_m2: f64,
    /// Link mass `m_l`, kg (gravity only). Default 1.
    pub link_mass_kg: f64,
    /// Axis to link centre of mass `l_c`, m. Default 0.15.
    pub link_com_m: f64,
    /// Point payload `m_p`, kg, ≥ 0. Default 0 (the paper's payload runs use 2).
    pub payload_kg: f64,
    /// Axis to payload `l_p`, m. Default 0.3.
    pub payload_arm_m: f64,
    /// Gravity in the plane of motion `g₀`, m/s². Default 0: a horizontal bench joint.
    pub gravity_m_s2: f64,
}

impl Default for JointConfig {
    fn default() -> Self {
        JointConfig {
            gear_ratio: 50.0,
            link_inertia_kg_m2: 0.05,
            link_mass_kg: 1.0,
            link_com_m: 0.15,
            payload_kg: 0.0,
            payload_arm_m: 0.3,
            gravity_m_s2: 0.0,
        }
    }
}

/// Motor and its drive's power stage and current loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// Rotor inertia on the motor shaft `J_m`, kg·m², ≥ 0 (`B = N²·J_m` = 0.25 at the link). Default 1e-4.
    pub rotor_inertia_motor_kg_m2: f64,
    /// Torque constant `K_t`, motor-side N·m per q-axis ampere, > 0: the value the drive
    /// converts torque and current with. Default 0.1.
    pub kt_nm_per_a: f64,
    /// The motor's true torque constant over `kt_nm_per_a`, > 0. Makers specify `K_t` within
    /// ±10 %, and sintered NdFeB magnets lose 0.09–0.12 % of their remanence per kelvin, so a
    /// hot motor makes less torque per ampere than its drive assumes. The drive converts with
    /// `kt_nm_per_a` and the rotor receives `kt_true_factor` times that torque. Default 1.
    pub kt_true_factor: f64,
    /// Temperature coefficient `α` of the true K_t, 1/K, in ±0.01: the rotor receives
    /// `max(0, 1 + α·ΔT)` times the torque above, `ΔT` the motor's temperature above ambient
    /// (`[thermal]`: its start rise and its I²R and friction heating). NdFeB magnets lose about
    /// 0.1–0.12 % of their flux per kelvin: −0.0011. Default 0 (off); the realistic preset
    /// sets −0.0011.
    pub kt_temperature_coefficient_per_k: f64,
    /// Gear efficiency `η` in (0, 1], the same in both power-flow directions, so the link sees
    /// `τ_m = η·N·K_t·i_q` exactly as the gateway models it. Default 0.9.
    pub efficiency: f64,
    /// Current limit `I_max`, A, > 0: setpoints are clamped to ±I_max. Default 20.
    pub current_max_a: f64,
    /// Current loop time constant (first-order lag), s, ≥ 0 (0 = ideal). Default 2e-4.
    pub current_loop_tau_s: f64,
    /// Phase resistance, Ω (copper loss `1.5·R·i_q²`, amplitude-invariant dq). Default 0.05.
    pub phase_resistance_ohm: f64,
    /// DC bus voltage, V, > 0. Default 24.
    pub bus_voltage_v: f64,
}

impl Default for MotorConfig {
    fn default() -> Self {
        MotorConfig {
            rotor_inertia_motor_kg_m2: 1.0e-4,
            kt_nm_per_a: 0.1,
            kt_true_factor: 1.0,
            kt_temperature_coefficient_per_k: 0.0,
            efficiency: 0.9,
            current_max_a: 20.0,
            current_loop_tau_s: 2.0e-4,
            phase_resistance_ohm: 0.05,
            bus_voltage_v: 24.0,
        }
    }
}

/// Motor-side LuGre friction, in link-side units (acting on the reflected motor velocity θ̇):
/// `ż = v − σ₀|v|z/s(v)`, `s(v) = F_c + (F_s−F_c)e^{−(v/v_s)²}`, `F = σ₀z + σ₁ż + σ₂v`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LuGreConfig {
    /// Coulomb level `F_c`, N·m. Default 1.0.
    pub coulomb_nm: f64,
    /// Stiction level `F_s`, N·m. Default 1.4.
    pub stiction_nm: f64,
    /// Stribeck velocity `v_s`, rad/s, > 0. Default 0.05.
    pub stribeck_velocity_rad_s: f64,
    /// Bristle stiffness `σ₀`, N·m/rad. Default 1e4 (presliding `F_c/σ₀` = 1e-4 rad).
    pub bristle_stiffness_nm_per_rad: f64,
    /// Bristle damping `σ₁`, N·m·s/rad. Default 100 (≈ critical for the presliding mode
    /// `2·√(σ₀·(J_l+B))` ≈ 110).
    pub bristle_damping_nm_s_per_rad: f64,
    /// Viscous coefficient `σ₂`, N·m·s/rad. Default 0.4.
    pub viscous_nm_s_per_rad: f64,
}

impl Default for LuGreConfig {
    fn default() -> Self {
        LuGreConfig {
            coulomb_nm: 1.0,
            stiction_nm: 1.4,
            stribeck_velocity_rad_s: 0.05,
            bristle_stiffness_nm_per_rad: 1.0e4,
            bristle_damping_nm_s_per_rad: 100.0,
            viscous_nm_s_per_rad: 0.4,
        }
    }
}

/// Link-side friction (output bearing and gear output stage), link-side units:
/// `τ = [F_c + (F_s−F_c)e^{−(|v|/v_s)^δ}]·tanh(v/ε) + F_v(T)·v` with
/// `F_c ← (F_c0·max(0, 1 + β·ΔT) + F_wear + μ_l·τ_load)·ρ(q)` (the same for `F_s`),
/// `τ_load = m_p·g_n·l_p` the payload's weight moment on the bearings (`g_n` =
/// [`STANDARD_GRAVITY_M_S2`], whatever the joint's orientation), `ρ(q)` the angle ripple, and
/// the viscous drift `F_v(T) = F_v0·max(0, 1 + α·ΔT)`, `ΔT` the joint (motor) temperature above
/// ambient. Only the load term is on by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkFrictionConfig {
    /// Coulomb level without payload `F_c0`, N·m. Default 1.5.
    pub coulomb_nm: f64,
    /// Stiction level without payload `F_s0`, N·m. Default 2.1.
    pub stiction_nm: f64,
    /// Stribeck velocity `v_s`, rad/s, > 0. Default 0.05.
    pub stribeck_velocity_rad_s: f64,
    /// Stribeck exponent `δ`, > 0. Default 2.
    pub stribeck_exponent: f64,
    /// Viscous coefficient `F_v0`, N·m·s/rad. Default 0.6 (total with the motor's σ₂: 1.0).
    pub viscous_nm_s_per_rad: f64,
    /// Smoothing velocity of the sign function `ε`, rad/s, > 0. Default 1e-5.
    pub tanh_velocity_rad_s: f64,
    /// Load coefficient `μ_l`, N·m of Coulomb friction per N·m of load. Default 0.05.
    pub load_coefficient: f64,
    /// Viscous temperature coefficient `α`, 1/K (negative: warm grease is thinner). Default 0 (off).
    pub viscous_temperature_coefficient_per_k: f64,
    /// Temperature coefficient `β` of the dry friction (`F_c0`, `F_s0`), 1/K. Default 0 (off).
    pub coulomb_temperature_coefficient_per_k: f64,
    /// Dry friction added by wear since identification `F_wear`, N·m (both levels). Default 0.
    pub wear_coulomb_nm: f64,
    /// Ripple of the dry friction with the link angle (`[friction.link.ripple]`). Default off.
    pub ripple: RippleConfig,
}

impl Default for LinkFrictionConfig {
    fn default() -> Self {
        LinkFrictionConfig {
            coulomb_nm: 1.5,
            stiction_nm: 2.1,
            stribeck_velocity_rad_s: 0.05,
            stribeck_exponent: 2.0,
            viscous_nm_s_per_rad: 0.6,
            tanh_velocity_rad_s: 1.0e-5,
            load_coefficient: 0.05,
            viscous_temperature_coefficient_per_k: 0.0,
            coulomb_temperature_coefficient_per_k: 0.0,
            wear_coulomb_nm: 0.0,
            ripple: RippleConfig::default(),
        }
    }
}

/// Both friction sources; totals by default: Coulomb 2.5 N·m, stiction 3.5 N·m, viscous 1.0 N·m·s/rad.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionConfig {
    /// Motor side (rotor bearings, gear input): LuGre.
    pub motor: LuGreConfig,
    /// Link side (output bearing): Stribeck + Coulomb + viscous with load dependence.
    pub link: LinkFrictionConfig,
}

/// What the drive measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Motor encoder resolution, bits per motor turn (1–32). Default 14.
    pub encoder_bits: u32,
    /// Bandwidth of the drive's velocity PLL (ODrive style, `k_p = 2ω`, `k_i = ω²`,
    /// `ω = 2π·f`), Hz, > 0. Default 160 (ω ≈ 1000 rad/s, ODrive's default).
    pub velocity_filter_bandwidth_hz: f64,
    /// Standard deviation of the measured q-axis current's white noise, A, ≥ 0. Default 0.05.
    pub current_noise_std_a: f64,
}

impl Default for SensorsConfig {
    fn default() -> Self {
        SensorsConfig {
            encoder_bits: 14,
            velocity_filter_bandwidth_hz: 160.0,
            current_noise_std_a: 0.05,
        }
    }
}

/// Lumped thermal model of the motor (with the gear) and of the drive's FETs:
/// `τ_th·Ṫ = R_th·P − (T − T_ambient)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalConfig {
    /// Ambient temperature, °C. Default 25.
    pub ambient_c: f64,
    /// Motor thermal resistance to ambient, K/W, ≥ 0 (heated by copper loss and friction). Default 1.5.
    pub motor_thermal_resistance_k_per_w: f64,
    /// Motor thermal time constant, s, > 0. Default 600.
    pub motor_thermal_time_constant_s: f64,
    /// FET on-resistance, Ω (loss `1.5·R_ds·i_q²`). Default 0.002.
    pub fet_resistance_ohm: f64,
    /// FET thermal resistance to ambient, K/W, ≥ 0. Default 2.
    pub fet_thermal_resistance_k_per_w: f64,
    /// FET thermal time constant, s, > 0. Default 30.
    pub fet_thermal_time_constant_s: f64,
    /// Motor temperature above ambient at the start (a joint warm from earlier work), K, ≥ 0.
    /// Default 0.
    pub start_rise_k: f64,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            ambient_c: 25.0,
            motor_thermal_resistance_k_per_w: 1.5,
            motor_thermal_time_constant_s: 600.0,
            fet_resistance_ohm: 0.002,
            fet_thermal_resistance_k_per_w: 2.0,
            fet_thermal_time_constant_s: 30.0,
            start_rise_k: 0.0,
        }
    }
}

/// The integrator's fixed sub-step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationConfig {
    /// Sub-step rate, Hz, 1000 to 100000. Absent: [`DEFAULT_RATE_HZ`](Self::DEFAULT_RATE_HZ)
    /// (20 kHz, 50 µs), or the rate of the drive's loop where that is faster: 40 kHz under a
    /// MIT or Damiao drive, whose PD runs at 40 kHz and must find sensors that moved at each
    /// evaluation ([`for_loop`](Self::for_loop)).
    pub rate_hz: Option<f64>,
}

impl IntegrationConfig {
    /// Lowest sub-step rate, Hz (a sub-step of 1 ms).
    pub const MIN_RATE_HZ: f64 = 1e3;
    /// Highest sub-step rate, Hz (10 µs): a plant stepped faster cannot keep up with the wall
    /// clock in sim-node, nor finish a run of the virtual clock in reasonable time.
    pub const MAX_RATE_HZ: f64 = 1e5;
    /// Sub-step rate without a `rate_hz` and without a faster drive loop, Hz.
    pub const DEFAULT_RATE_HZ: f64 = 20e3;

    /// The sub-step rate, Hz: `rate_hz`, or [`DEFAULT_RATE_HZ`](Self::DEFAULT_RATE_HZ).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz.unwrap_or(Self::DEFAULT_RATE_HZ)
    }

    /// The integration under a drive (`drive`, e.g. "a MIT drive's PD") whose loop runs at
    /// `loop_rate_hz`: a configured rate at least as fast is kept; without one, the faster of
    /// the default and the loop's rate. A configured rate below the loop's is refused, naming
    /// it: each loop evaluation would then find the sensors of the one before.
    pub fn for_loop(&self, loop_rate_hz: f64, drive: &str) -> Result<Self, ConfigError> {
        match self.rate_hz {
            None => Ok(IntegrationConfig {
                rate_hz: Some(Self::DEFAULT_RATE_HZ.max(loop_rate_hz)),
            }),
            Some(rate_hz) if rate_hz >= loop_rate_hz => Ok(self.clone()),
            Some(rate_hz) => Err(invalid(
                "integration.rate_hz",
                rate_hz,
                &format!(
                    "{drive} runs at {loop_rate_hz} Hz and each evaluation must see sensors that \
                     moved: integrate at least that fast (or leave rate_hz out)"
                ),
            )),
        }
    }

    /// Checks a configured `rate_hz` against [`MIN_RATE_HZ`](Self::MIN_RATE_HZ) and
    /// [`MAX_RATE_HZ`](Self::MAX_RATE_HZ).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self.rate_hz {
            Some(rate_hz) if !(Self::MIN_RATE_HZ..=Self::MAX_RATE_HZ).contains(&rate_hz) => {
                Err(invalid(
                    "integration.rate_hz",
                    rate_hz,
                    &format!("must be {} to {} Hz", Self::MIN_RATE_HZ, Self::MAX_RATE_HZ),
                ))
            }
            _ => Ok(()),
        }
    }
}

/// Elastic joint (dual encoder): the gear is a torsion spring-damper between motor and link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElasticConfig {
    /// Joint stiffness `K_j`, N·m/rad, > 0. Default 5000.
    pub stiffness_nm_per_rad: f64,
    /// Joint damping `D_j`, N·m·s/rad, ≥ 0. Default 1.
    pub damping_nm_s_per_rad: f64,
    /// Link-side encoder resolution, bits per link turn (1–32). Default 19.
    pub link_encoder_bits: u32,
}

impl Default for ElasticConfig {
    fn default() -> Self {
        ElasticConfig {
            stiffness_nm_per_rad: 5000.0,
            damping_nm_s_per_rad: 1.0,
            link_encoder_bits: 19,
        }
    }
}

/// The whole single-joint plant; `Default` is the simulated testbed joint the README describes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Gear, link, payload and gravity (`[joint]`).
    pub joint: JointConfig,
    /// Rotor, torque constant, current loop and DC bus (`[motor]`).
    pub motor: MotorConfig,
    /// Motor-side LuGre and link-side Stribeck friction (`[friction.motor]`, `[friction.link]`).
    pub friction: FrictionConfig,
    /// Encoder resolution, velocity PLL and current noise (`[sensors]`).
    pub sensors: SensorsConfig,
    /// Motor and FET temperatures (`[thermal]`).
    pub thermal: ThermalConfig,
    /// The integrator's sub-step rate (`[integration]`; under a MIT drive at least 40 kHz).
    pub integration: IntegrationConfig,
    /// `None` (no `[elastic]` table): rigid joint.
    pub elastic: Option<ElasticConfig>,
    /// A wall the link runs into (`[contact]`); `None`: free motion.
    pub contact: Option<ContactConfig>,
    /// External torque on the link over time, e.g. `disturbance = ["step:1:2", "sine:0.5:2"]`
    /// (see [`Disturbance`]). Default none.
    pub disturbance: Vec<Disturbance>,
}

impl PlantConfig {
    /// Parses and validates a TOML document; missing keys take their defaults, unknown keys are errors.
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        Self::parse(s, "<string>")
    }

    /// Reads (a regular file of at most
    /// [`MAX_CONFIG_FILE_BYTES`](crate::config_file::MAX_CONFIG_FILE_BYTES)), parses and
    /// validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_config_file(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    fn parse(s: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: PlantConfig = toml::from_str(s).map_err(|source| ConfigError::Parse {
            origin: origin.to_string(),
            source: Box::new(source),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value's physical range; the error names the first offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let j = &self.joint;
        positive("joint.gear_ratio", j.gear_ratio)?;
        non_negative("joint.link_inertia_kg_m2", j.link_inertia_kg_m2)?;
        non_negative("joint.link_mass_kg", j.link_mass_kg)?;
        finite("joint.link_com_m", j.link_com_m)?;
        non_negative("joint.payload_kg", j.payload_kg)?;
        finite("joint.payload_arm_m", j.payload_arm_m)?;
        non_negative("joint.gravity_m_s2", j.gravity_m_s2)?;
        let m = &self.motor;
        non_negative(
            "motor.rotor_inertia_motor_kg_m2",
            m.rotor_inertia_motor_kg_m2,
        )?;
        positive("motor.kt_nm_per_a", m.kt_nm_per_a)?;
        positive("motor.kt_true_factor", m.kt_true_factor)?;
        finite(
            "motor.kt_temperature_coefficient_per_k",
            m.kt_temperature_coefficient_per_k,
        )?;
        if m.kt_temperature_coefficient_per_k.abs() > MAX_KT_TEMPERATURE_COEFFICIENT_PER_K {
            return Err(invalid(
                "motor.kt_temperature_coefficient_per_k",
                m.kt_temperature_coefficient_per_k,
                &format!(
                    "must be within ±{MAX_KT_TEMPERATURE_COEFFICIENT_PER_K} per K (NdFeB: −0.0011)"
                ),
            ));
        }
        positive("motor.efficiency", m.efficiency)?;
        if m.efficiency > 1.0 {
            return Err(invalid(
                "motor.efficiency",
                m.efficiency,
                "must be in (0, 1]",
            ));
        }
        positive("motor.current_max_a", m.current_max_a)?;
        non_negative("motor.current_loop_tau_s", m.current_loop_tau_s)?;
        non_negative("motor.phase_resistance_ohm", m.phase_resistance_ohm)?;
        positive("motor.bus_voltage_v", m.bus_voltage_v)?;
        if self.single_joint_model().total_inertia_kg_m2() <= 0.0 {
            return Err(invalid(
                "joint.link_inertia_kg_m2",
                j.link_inertia_kg_m2,
                "total inertia must be > 0",
            ));
        }
        validate_lugre("friction.motor", &self.friction.motor)?;
        validate_link_friction("friction.link", &self.friction.link)?;
        validate_sensors("sensors", &self.sensors)?;
        let t = &self.thermal;
        finite("thermal.ambient_c", t.ambient_c)?;
        non_negative(
            "thermal.motor_thermal_resistance_k_per_w",
            t.motor_thermal_resistance_k_per_w,
        )?;
        positive(
            "thermal.motor_thermal_time_constant_s",
            t.motor_thermal_time_constant_s,
        )?;
        non_negative("thermal.fet_resistance_ohm", t.fet_resistance_ohm)?;
        non_negative(
            "thermal.fet_thermal_resistance_k_per_w",
            t.fet_thermal_resistance_k_per_w,
        )?;
        positive(
            "thermal.fet_thermal_time_constant_s",
            t.fet_thermal_time_constant_s,
        )?;
        non_negative("thermal.start_rise_k", t.start_rise_k)?;
        self.integration.validate()?;
        if let Some(e) = &self.elastic {
            self.validate_elastic(e)?;
        }
        if let Some(contact) = &self.contact {
            // The wall pushes the link: the whole joint when rigid, the link body when elastic.
            let model = self.single_joint_model();
            let inertia_kg_m2 = match self.elastic {
                Some(_) => model.link_side_inertia_kg_m2(),
                None => model.total_inertia_kg_m2(),
            };
            contact.validate(1.0 / self.integration.rate_hz(), inertia_kg_m2)?;
        }
        Ok(())
    }

    fn validate_elastic(&self, e: &ElasticConfig) -> Result<(), ConfigError> {
        positive("elastic.stiffness_nm_per_rad", e.stiffness_nm_per_rad)?;
        non_negative("elastic.damping_nm_s_per_rad", e.damping_nm_s_per_rad)?;
        bits("elastic.link_encoder_bits", e.link_encoder_bits)?;
        let link = self.single_joint_model().link_side_inertia_kg_m2();
        let rotor = self.rotor_inertia_kg_m2();
        if link <= 0.0 || rotor <= 0.0 {
            return Err(invalid(
                "motor.rotor_inertia_motor_kg_m2",
                self.motor.rotor_inertia_motor_kg_m2,
                "an elastic joint needs link and rotor inertia > 0",
            ));
        }
        // The spring and damper are integrated explicitly: keep ω·h and D·h/m well inside stability.
        let h = 1.0 / self.integration.rate_hz();
        let inv_mass = 1.0 / link + 1.0 / rotor;
        if h * (e.stiffness_nm_per_rad * inv_mass).sqrt() > 0.5
            || h * e.damping_nm_s_per_rad * inv_mass > 0.5
        {
            return Err(invalid(
                "elastic.stiffness_nm_per_rad",
                e.stiffness_nm_per_rad,
                "joint mode too fast for integration.rate_hz (need ω·h ≤ 0.5 and D·h·(1/M+1/B) ≤ 0.5)",
            ));
        }
        Ok(())
    }

    /// Reflected rotor inertia `B = N²·J_m`, kg·m².
    pub fn rotor_inertia_kg_m2(&self) -> f64 {
        self.joint.gear_ratio.powi(2) * self.motor.rotor_inertia_motor_kg_m2
    }

    /// The true rigid-body model of this plant.
    pub fn single_joint_model(&self) -> SingleJoint {
        let j = &self.joint;
        SingleJoint {
            link_inertia_kg_m2: j.link_inertia_kg_m2,
            rotor_inertia_kg_m2: self.rotor_inertia_kg_m2(),
            link_mass_kg: j.link_mass_kg,
            link_com_m: j.link_com_m,
            payload_kg: j.payload_kg,
            payload_arm_m: j.payload_arm_m,
            gravity_m_s2: j.gravity_m_s2,
        }
    }

    /// Link-side motor torque per ampere `η·N·K_t` as the drive reckons it, N·m/A.
    pub fn torque_per_amp_nm_per_a(&self) -> f64 {
        self.motor.efficiency * self.joint.gear_ratio * self.motor.kt_nm_per_a
    }

    /// Link-side motor torque per ampere the rotor really receives, N·m/A: the drive's
    /// [`torque_per_amp_nm_per_a`](Self::torque_per_amp_nm_per_a) times `kt_true_factor`.
    pub fn true_torque_per_amp_nm_per_a(&self) -> f64 {
        self.torque_per_amp_nm_per_a() * self.motor.kt_true_factor
    }

    /// Load torque of the link friction's load dependence, `τ_load = m_p·g_n·l_p`, N·m.
    pub fn friction_load_nm(&self) -> f64 {
        self.joint.payload_kg * STANDARD_GRAVITY_M_S2 * self.joint.payload_arm_m.abs()
    }
}

pub(crate) fn validate_lugre(section: &str, f: &LuGreConfig) -> Result<(), ConfigError> {
    non_negative(&format!("{section}.coulomb_nm"), f.coulomb_nm)?;
    non_negative(&format!("{section}.stiction_nm"), f.stiction_nm)?;
    positive(
        &format!("{section}.stribeck_velocity_rad_s"),
        f.stribeck_velocity_rad_s,
    )?;
    non_negative(
        &format!("{section}.bristle_stiffness_nm_per_rad"),
        f.bristle_stiffness_nm_per_rad,
    )?;
    non_negative(
        &format!("{section}.bristle_damping_nm_s_per_rad"),
        f.bristle_damping_nm_s_per_rad,
    )?;
    non_negative(
        &format!("{section}.viscous_nm_s_per_rad"),
        f.viscous_nm_s_per_rad,
    )?;
    let has_dry_friction = f.coulomb_nm > 0.0 || f.stiction_nm > 0.0;
    if has_dry_friction
        && (f.coulomb_nm == 0.0 || f.stiction_nm == 0.0 || f.bristle_stiffness_nm_per_rad == 0.0)
    {
        return Err(invalid(
            &format!("{section}.bristle_stiffness_nm_per_rad"),
            f.bristle_stiffness_nm_per_rad,
            "LuGre dry friction needs coulomb_nm, stiction_nm and bristle_stiffness_nm_per_rad all > 0 (or all 0)",
        ));
    }
    Ok(())
}

pub(crate) fn validate_link_friction(
    section: &str,
    f: &LinkFrictionConfig,
) -> Result<(), ConfigError> {
    non_negative(&format!("{section}.coulomb_nm"), f.coulomb_nm)?;
    non_negative(&format!("{section}.stiction_nm"), f.stiction_nm)?;
    positive(
        &format!("{section}.stribeck_velocity_rad_s"),
        f.stribeck_velocity_rad_s,
    )?;
    positive(&format!("{section}.stribeck_exponent"), f.stribeck_exponent)?;
    non_negative(
        &format!("{section}.viscous_nm_s_per_rad"),
        f.viscous_nm_s_per_rad,
    )?;
    positive(
        &format!("{section}.tanh_velocity_rad_s"),
        f.tanh_velocity_rad_s,
    )?;
    non_negative(&format!("{section}.load_coefficient"), f.load_coefficient)?;
    for (key, value) in [
        (
            "viscous_temperature_coefficient_per_k",
            f.viscous_temperature_coefficient_per_k,
        ),
        (
            "coulomb_temperature_coefficient_per_k",
            f.coulomb_temperature_coefficient_per_k,
        ),
    ] {
        finite(&format!("{section}.{key}"), value)?;
    }
    non_negative(&format!("{section}.wear_coulomb_nm"), f.wear_coulomb_nm)?;
    f.ripple.validate(&format!("{section}.ripple"))
}

pub(crate) fn validate_sensors(section: &str, s: &SensorsConfig) -> Result<(), ConfigError> {
    bits(&format!("{section}.encoder_bits"), s.encoder_bits)?;
    positive(
        &format!("{section}.velocity_filter_bandwidth_hz"),
        s.velocity_filter_bandwidth_hz,
    )?;
    non_negative(
        &format!("{section}.current_noise_std_a"),
        s.current_noise_std_a,
    )
}

pub(crate) fn invalid(key: &str, value: impl ToString, reason: &str) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

pub(crate) fn finite(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, value, "must be a finite number"))
    }
}

pub(crate) fn non_negative(key: &str, value: f64) -> Result<(), ConfigError> {
    finite(key, value)?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be ≥ 0"))
    }
}

pub(crate) fn positive(key: &str, value: f64) -> Result<(), ConfigError> {
    finite(key, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be > 0"))
    }
}

fn bits(key: &str, value: u32) -> Result<(), ConfigError> {
    if (1..=32).contains(&value) {
        Ok(())
    } else {
        Err(invalid(key, value, "must be 1 to 32 bits"))
    }
}
