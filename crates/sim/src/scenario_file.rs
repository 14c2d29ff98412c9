//! Scenario files: a TOML file holding any of `Scenario`'s fields, every part
//! and field it leaves out the `paper` scenario's, so a file says only how
//! a flight differs (a fault that steps, a stronger gust, another sensor
//! range). Units are those of `Scenario` (SI: s, rad, rad/s, rad/s^2, Hz);
//! an unknown key or a bad value is refused with its key path.
//!
//! ```toml
//! name = "roll_sensor_step"
//! [fault]
//! amplitude = [0.0873, 0.0, 0.0]   # 5 deg on the roll channel
//! start = 6.0
//! width = 0.02                     # as good as a step
//! ```

use std::path::Path;

use skyhold_control::{Error, Result};

use crate::scenario::Scenario;
use crate::toml_file;

impl Scenario {
    /// Parses and validates a scenario file's text; a file that names no
    /// scenario is called `default_name`.
    pub fn from_toml_str(text: &str, default_name: &str) -> Result<Self> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| toml_file::parse_error(text, &e, "scenario"))?;
        let named = table.contains_key("name");
        let mut scenario: Scenario =
            toml::from_str(text).map_err(|e| toml_file::parse_error(text, &e, "scenario"))?;
        if !named {
            scenario.name = default_name.to_string();
        }
        let violations = scenario.validate();
        if violations.is_empty() {
            Ok(scenario)
        } else {
            Err(Error::InvalidArgument(violations))
        }
    }

    /// `from_toml_str` of a file (named after its stem unless it says), its
    /// path added to every message.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let stem = path
            .file_stem()
            .map_or_else(|| "scenario".into(), |s| s.to_string_lossy());
        toml_file::read(path, "scenario", |text| Self::from_toml_str(text, &stem))
    }

    /// A built-in scenario by name, or a scenario file: what `--scenario` takes.
    /// A built-in name wins over a file of that name in the working directory.
    pub fn named_or_file(spec: &str) -> Result<Self> {
        match Self::by_name(spec) {
            Ok(named) => Ok(named),
            Err(_) if spec.ends_with(".toml") || Path::new(spec).is_file() => Self::from_file(spec),
            Err(unknown) => Err(unknown),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_paper_scenario_named_for_the_file() {
        let s = Scenario::from_toml_str("", "mine").unwrap();
        assert_eq!(s.name, "mine");
        assert_eq!(
            Scenario {
                name: "paper".into(),
                ..s
            },
            Scenario::paper()
        );
    }

    #[test]
    fn a_file_changes_only_what_it_gives() {
        let text = "name = \"step\"\n[fault]\namplitude = [0.1, 0.0, 0.0]\nwidth = 0.02\n\
                    [gust]\nenabled = false\n";
        let s = Scenario::from_toml_str(text, "unused").unwrap();
        let paper = Scenario::paper();
        assert_eq!(s.name, "step");
        assert_eq!(s.fault.amplitude, nalgebra::Vector3::new(0.1, 0.0, 0.0));
        assert_eq!(s.fault.width, 0.02);
        assert_eq!(s.fault.start, paper.fault.start);
        assert!(s.fault.enabled && !s.gust.enabled);
        assert_eq!(s.gust.amplitude, paper.gust.amplitude);
        assert_eq!(s.noise, paper.noise);
    }

    #[test]
    fn bad_files_name_the_key() {
        for (text, key) in [
            ("[fault]\nwidht = 0.1\n", "fault.widht"),
            ("[fault]\nwidth = \"fast\"\n", "fault.width"),
            ("[fault]\nwidth = 0.0\n", "fault.width"),
            ("[gust]\namplitude = [1.0, 2.0]\n", "gust.amplitude"),
            ("duration = -3.0\n", "duration"),
            ("control_rate_hz = 300.0\n", "control_rate_hz"),
            ("extra = 1\n", "extra"),
            ("yaw_mode = \"sideways\"\n", "yaw_mode"),
            (
                "[sensor_range]\nrol = { min = -0.3, max = 0.3 }\n",
                "sensor_range.rol",
            ),
        ] {
            let err = Scenario::from_toml_str(text, "x").unwrap_err();
            let Error::InvalidArgument(v) = &err else {
                panic!("{text:?}: {err}");
            };
            assert_eq!(v[0].field, key, "{text:?}: {err}");
        }
    }

    #[test]
    fn the_documented_example_is_a_valid_file() {
        let doc = include_str!("../../../docs/scenario.md");
        let section = &doc[doc.find("### Scenario files").unwrap()..];
        let start = section.find("```toml\n").unwrap() + "```toml\n".len();
        let text = &section[start..start + section[start..].find("```").unwrap()];
        let s = Scenario::from_toml_str(text, "documented").unwrap();
        assert_eq!(s.fault.start, 6.0);
        assert_eq!(s.sensor_range.yaw, None);
        assert_eq!(s.sensor_range.roll.unwrap().max, 0.5);
    }

    #[test]
    fn the_documented_fields_are_the_scenarios() {
        let doc = include_str!("../../../docs/scenario.md");
        let section = &doc[doc.find("### Scenario files").unwrap()..];
        let section = &section[..section.find("```toml").unwrap()];
        let mut paper = Scenario::paper();
        paper.airspeed = Some(25.0);
        paper.sensor_range.yaw = paper.sensor_range.roll;
        let table = toml::Table::try_from(&paper).unwrap();
        for (key, value) in &table {
            let toml::Value::Table(fields) = value else {
                assert!(
                    section.contains(&format!("`{key}`")),
                    "{key} is not documented"
                );
                continue;
            };
            assert!(
                section.contains(&format!("`[{key}]`")),
                "[{key}] is not documented"
            );
            for field in fields.keys() {
                assert!(section.contains(&format!("`{field}`")), "{key}.{field}");
            }
        }
    }

    #[test]
    fn names_and_files_are_told_apart() {
        assert_eq!(Scenario::named_or_file("paper").unwrap(), Scenario::paper());
        let err = Scenario::named_or_file("no/such/file.toml").unwrap_err();
        assert!(err.to_string().contains("cannot read"), "{err}");
        assert!(Scenario::named_or_file("nope").is_err());
    }
}
