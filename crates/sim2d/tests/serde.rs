//! The config-file (serde) forms of `SensorProfile` and `CrashRule`, and their command-line
//! names.

mod common;

use serde::{Deserialize, Serialize};
use sim2d::{CrashRule, SensorProfile};

#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Settings {
    profile: SensorProfile,
    crash: CrashRule,
}

#[test]
fn profiles_and_crash_rules_read_and_write_as_named_tables() {
    let s: Settings = toml::from_str(
        "profile = \"gym-gazebo\"\ncrash = { rule = \"scan-below\", distance = 0.3 }\n",
    )
    .unwrap();
    assert_eq!(
        s,
        Settings {
            profile: SensorProfile::GymGazebo,
            crash: CrashRule::ScanBelow { distance: 0.3 },
        }
    );
    // The distance defaults to 0.2 m; `scan` is accepted for `scan-below`.
    let s: Settings = toml::from_str("profile = \"paper\"\ncrash = { rule = \"scan\" }\n").unwrap();
    assert_eq!(s.crash, CrashRule::ScanBelow { distance: 0.2 });
    let s: Settings =
        toml::from_str("profile = \"paper\"\ncrash = { rule = \"clearance\" }\n").unwrap();
    assert_eq!(s.crash, CrashRule::default());
    // Round trip, and the written names are the command line's.
    for profile in SensorProfile::ALL {
        for crash in [
            CrashRule::Clearance { distance: 0.25 },
            CrashRule::ScanBelow { distance: 0.15 },
        ] {
            let s = Settings { profile, crash };
            let text = toml::to_string(&s).unwrap();
            assert!(text.contains(profile.name()), "{text}");
            assert_eq!(toml::from_str::<Settings>(&text).unwrap(), s);
        }
    }
}

#[test]
fn unknown_profiles_rules_and_keys_are_errors_naming_them() {
    let e =
        common::parse_error::<Settings>("profile = \"lidar\"\ncrash = { rule = \"clearance\" }\n");
    assert!(e.contains("lidar"), "{e}");
    let e = common::parse_error::<Settings>("profile = \"paper\"\ncrash = { rule = \"bump\" }\n");
    assert!(e.contains("bump"), "{e}");
    let e = common::parse_error::<Settings>(
        "profile = \"paper\"\ncrash = { rule = \"clearance\", distnace = 0.2 }\n",
    );
    assert!(e.contains("distnace"), "{e}");
}

#[test]
fn crash_rules_by_name_are_the_serde_names_at_the_default_distance() {
    let distance = sim2d::world::DEFAULT_CRASH_DISTANCE;
    assert_eq!(
        CrashRule::from_name("clearance"),
        Some(CrashRule::Clearance { distance })
    );
    assert_eq!(
        CrashRule::from_name("scan-below"),
        Some(CrashRule::ScanBelow { distance })
    );
    assert_eq!("scan".parse(), Ok(CrashRule::ScanBelow { distance }));
    for name in CrashRule::NAMES {
        let rule = CrashRule::from_name(name).unwrap();
        assert_eq!(rule.name(), name);
        assert_eq!(name.parse(), Ok(rule));
        // The same name in a config file reads the same rule, and is written back as it.
        let text = format!("profile = \"paper\"\ncrash = {{ rule = \"{name}\" }}\n");
        let s: Settings = toml::from_str(&text).unwrap();
        assert_eq!(s.crash, rule);
        assert!(
            toml::to_string(&s)
                .unwrap()
                .contains(&format!("\"{name}\""))
        );
    }
}

#[test]
fn an_unknown_crash_rule_names_itself_and_every_rule() {
    assert_eq!(CrashRule::from_name("bump"), None);
    assert_eq!(CrashRule::from_name("Clearance"), None);
    let msg = "bump".parse::<CrashRule>().unwrap_err().to_string();
    assert_eq!(msg, r#"unknown crash rule "bump": clearance or scan-below"#);
    for name in CrashRule::NAMES {
        assert!(msg.contains(name), "{msg}");
    }
}
