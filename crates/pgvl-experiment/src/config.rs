//! Layered configuration: built-in defaults ← `--config FILE` (TOML, or a previous run's
//! `config.json`) ← `--set key=value` ← `--seed N`. Every key is checked against the
//! defaults, so a typo is an error naming the key rather than a silently ignored setting.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;
use toml::{Table, Value};

use crate::ExperimentError;

/// Resolves a config of type `C` from its defaults, an optional file and `--set` overrides.
pub fn resolve<C: Serialize + DeserializeOwned + Default>(
    file: Option<&Path>,
    sets: &[String],
    seed: Option<u64>,
) -> Result<C, ExperimentError> {
    resolve_layers(C::default(), file, sets, seed)
}

/// As [`resolve`], from the given defaults (e.g. a `--scale` preset) rather than `C::default()`.
pub fn resolve_from<C: Serialize + DeserializeOwned>(
    defaults: C,
    file: Option<&Path>,
    sets: &[String],
) -> Result<C, ExperimentError> {
    resolve_layers(defaults, file, sets, None)
}

/// As [`resolve_from`], with the overrides given as one table of keys (nested tables for dotted
/// keys, e.g. from a program's keyword arguments) rather than a file and `--set`s; `origin`
/// starts each error message (`pgvl.make("grid"): `). Every key is checked as `--set`'s are.
pub fn resolve_table<C: Serialize + DeserializeOwned>(
    defaults: C,
    over: Table,
    origin: &str,
) -> Result<C, ExperimentError> {
    let Value::Table(mut table) = Value::try_from(defaults).expect("defaults serialise to TOML") else {
        unreachable!("a config is a table")
    };
    merge(&mut table, over, "", &|key, message| ExperimentError::ConfigKey {
        origin: origin.to_string(),
        key: key.into(),
        message,
    })?;
    deserialize(table)
}

fn resolve_layers<C: Serialize + DeserializeOwned>(
    defaults: C,
    file: Option<&Path>,
    sets: &[String],
    seed: Option<u64>,
) -> Result<C, ExperimentError> {
    let Value::Table(mut table) = Value::try_from(defaults).expect("defaults serialise to TOML") else {
        unreachable!("a config is a table")
    };
    if let Some(path) = file {
        let over = read_file(path)?;
        merge(&mut table, over, "", &|key, message| ExperimentError::ConfigKey {
            origin: format!("{}: ", path.display()),
            key: key.into(),
            message,
        })?;
    }
    for set in sets {
        let (key, raw) = set.split_once('=').ok_or_else(|| {
            ExperimentError::input(format!(
                "--set {set}: expected key=value, e.g. --set splits.plan.episodes=100"
            ))
        })?;
        let over = nested(key.trim(), parse_value(raw.trim()));
        merge(&mut table, over, "", &|key, message| ExperimentError::ConfigKey {
            origin: format!("--set {set}: "),
            key: key.into(),
            message,
        })?;
    }
    if let Some(seed) = seed {
        table.insert(
            "seed".into(),
            Value::Integer(i64::try_from(seed).map_err(|_| {
                ExperimentError::input(format!("--seed {seed}: expected an integer below 2^63"))
            })?),
        );
    }
    deserialize(table)
}

/// The config of a merged table, naming the key whose value does not fit.
fn deserialize<C: DeserializeOwned>(table: Table) -> Result<C, ExperimentError> {
    serde_path_to_error::deserialize(Value::Table(table)).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| {
            let path = e.path().to_string();
            let message = e.inner().message().trim().to_string();
            if path.is_empty() || path == "." {
                ExperimentError::input(format!("config: {message}"))
            } else {
                ExperimentError::ConfigKey { origin: "config ".into(), key: path, message }
            }
        },
    )
}

/// A `--set` value: TOML syntax where it parses (`3`, `1.5`, `true`, `"a"`), else a bare string.
fn parse_value(raw: &str) -> Value {
    toml::from_str::<Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()))
}

/// `a.b.c` = v as nested tables.
fn nested(key: &str, value: Value) -> Table {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or_default();
    let mut table = Table::from_iter([(last.to_string(), value)]);
    while let Some(p) = parts.pop() {
        table = Table::from_iter([(p.to_string(), Value::Table(table))]);
    }
    table
}

fn read_file(path: &Path) -> Result<Table, ExperimentError> {
    let text = pgvl_data::read_text(path)
        .map_err(|e| ExperimentError::input(format!("--config {}: {e}", path.display())))?;
    if path.extension().is_some_and(|e| e == "json") {
        let json: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| ExperimentError::input(format!("{}: invalid JSON: {e}", path.display())))?;
        let mut json = saved_config(json);
        drop_nulls(&mut json);
        return match Value::try_from(json) {
            Ok(Value::Table(t)) => Ok(t),
            Ok(_) => Err(ExperimentError::input(format!(
                "{}: expected a JSON object of config keys (or a config.json that pgvl saved)",
                path.display()
            ))),
            Err(e) => Err(ExperimentError::input(format!(
                "{}: a value has no config form ({e}; expected a JSON object of config keys)",
                path.display()
            ))),
        };
    }
    toml::from_str::<Table>(&text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let at = line.map(|l| format!(" at line {l}")).unwrap_or_default();
        ExperimentError::input(format!("{}: invalid TOML{at}: {}", path.display(), e.message().trim()))
    })
}

/// The config keys of a `config.json` that pgvl saved: a checkpoint's (`kind`, `architecture`,
/// ..., the stage's training config under `train`) gives its `train` object; an experiment's
/// (`pgvl reproduce`: `config` beside `scale`, `seeds` or `demos`) its `config` object; any other
/// document (a `generate` or `dagger` folder's config, which is the config itself) is returned
/// as it is.
fn saved_config(json: serde_json::Value) -> serde_json::Value {
    let serde_json::Value::Object(mut obj) = json else { return json };
    let checkpoint = obj.contains_key("kind")
        && obj.contains_key("architecture")
        && obj.get("train").is_some_and(serde_json::Value::is_object);
    if checkpoint {
        return obj.remove("train").unwrap_or_default();
    }
    let experiment = obj.get("config").is_some_and(serde_json::Value::is_object)
        && obj.keys().all(|k| matches!(k.as_str(), "config" | "scale" | "seeds" | "demos"));
    if experiment {
        return obj.remove("config").unwrap_or_default();
    }
    serde_json::Value::Object(obj)
}

/// The `scale` an experiment's saved `config.json` names, if `path` is one.
pub fn saved_scale(path: &Path) -> Option<crate::settings::Scale> {
    let text = std::fs::read_to_string(path).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    json.get("config")?;
    serde_json::from_value(json.get("scale")?.clone()).ok()
}

/// Removes the `null` members of every object: JSON's `null` is an absent optional key, which
/// TOML (and so a config's defaults) leaves out.
fn drop_nulls(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(obj) => {
            obj.retain(|_, m| !m.is_null());
            obj.values_mut().for_each(drop_nulls);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(drop_nulls),
        _ => {}
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "true or false",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table of keys",
    }
}

/// Merges `over` into `base`, where every key of `over` must exist in `base` with a value of
/// the same kind (an integer is accepted for a number).
fn merge(
    base: &mut Table,
    over: Table,
    prefix: &str,
    err: &dyn Fn(&str, String) -> ExperimentError,
) -> Result<(), ExperimentError> {
    for (key, value) in over {
        let full = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
        let Some(slot) = base.get_mut(&key) else {
            let known: Vec<&str> = base.keys().map(String::as_str).collect();
            return Err(err(&full, format!("unknown key; expected one of: {}", known.join(", "))));
        };
        match (slot, value) {
            (Value::Table(b), Value::Table(o)) => merge(b, o, &full, err)?,
            (slot @ Value::Float(_), Value::Integer(i)) => *slot = Value::Float(i as f64),
            (slot @ Value::Integer(_), Value::Integer(i)) => {
                if i < 0 {
                    return Err(err(&full, format!("expected a non-negative integer, found {i}")));
                }
                *slot = Value::Integer(i);
            }
            (slot, value) if std::mem::discriminant(slot) == std::mem::discriminant(&value) => *slot = value,
            (slot, value) => {
                let found = match &value {
                    Value::String(s) => format!("\"{s}\""),
                    other => other.to_string(),
                };
                return Err(err(&full, format!("expected {}, found {found}", kind(slot))));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        n: usize,
        rate: f64,
        on: bool,
    }
    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Cfg {
        seed: u64,
        name: String,
        inner: Inner,
    }
    impl Default for Cfg {
        fn default() -> Self {
            Self { seed: 0, name: "grid".into(), inner: Inner { n: 3, rate: 0.5, on: false } }
        }
    }

    fn sets(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn overrides_apply_in_order() {
        let c: Cfg =
            resolve(None, &sets(&["inner.n=7", "inner.rate=2", "inner.on=true", "name=x"]), Some(9)).unwrap();
        assert_eq!(c, Cfg { seed: 9, name: "x".into(), inner: Inner { n: 7, rate: 2.0, on: true } });
    }

    #[test]
    fn bad_overrides_name_the_key() {
        let e = resolve::<Cfg>(None, &sets(&["inner.m=1"]), None).unwrap_err().to_string();
        assert!(e.contains("inner.m") && e.contains("unknown key") && e.contains("rate"), "{e}");
        let e = resolve::<Cfg>(None, &sets(&["inner.n=-3"]), None).unwrap_err().to_string();
        assert!(e.contains("non-negative") && e.contains("-3"), "{e}");
        let e = resolve::<Cfg>(None, &sets(&["inner.n=abc"]), None).unwrap_err().to_string();
        assert!(e.contains("expected an integer") && e.contains("\"abc\""), "{e}");
        let e = resolve::<Cfg>(None, &sets(&["inner.n"]), None).unwrap_err().to_string();
        assert!(e.contains("key=value"), "{e}");
    }

    /// Random `--set` layers and config files over real config types: every one resolves or
    /// fails with an error, none panics (a bounded, seeded fuzzer).
    #[test]
    fn random_layers_resolve_or_fail_cleanly() {
        let keys = [
            "seed",
            "fit",
            "fit.lr",
            "fit.epochs",
            "fit.batch_size",
            "fit.schedule",
            "policy",
            "policy.hidden",
            "policy.head",
            "splits.plan.episodes",
            "splits",
            "splits.auto",
            "x.y.z",
            "",
            ".",
            "fit..lr",
            "stay_steps",
        ];
        let values = [
            "1",
            "-1",
            "0",
            "1e400",
            "nan",
            "inf",
            r#""""#,
            "[1, 2]",
            "[[1]]",
            "{a = 1}",
            "true",
            "18446744073709551616",
            r#""cosine""#,
            r#""x""#,
            "",
            "=",
            "[",
            "1.5",
            "9223372036854775807",
            "[100000000]",
            "'''",
        ];
        let dir = std::env::temp_dir().join(format!("pgvl-config-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rng = pgvl_world::SplitMix64::new(3);
        let mut pick = |n: usize| rng.below(n as u64) as usize;
        for case in 0..3000u64 {
            let layers: Vec<String> = (0..=pick(3))
                .map(|_| format!("{}={}", keys[pick(keys.len())], values[pick(values.len())]))
                .collect();
            let file = case.is_multiple_of(3).then(|| {
                let path = dir.join(if case.is_multiple_of(2) { "c.toml" } else { "c.json" });
                let text: String = (0..=pick(3))
                    .map(|_| format!("{} = {}\n", keys[pick(keys.len())], values[pick(values.len())]))
                    .collect();
                std::fs::write(&path, text).unwrap();
                path
            });
            let run = std::panic::catch_unwind(|| {
                let _ = resolve::<pgvl_learn::PolicyTrainConfig>(file.as_deref(), &layers, Some(case));
                let _ = resolve::<pgvl_data::DatasetConfig>(file.as_deref(), &layers, None);
                let _ = resolve::<Cfg>(file.as_deref(), &layers, None);
            });
            assert!(run.is_ok(), "case {case}: {layers:?} panicked");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
