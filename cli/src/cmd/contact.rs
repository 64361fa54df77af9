//! `spherojam contact CASES.json [-o OUT.json]`: the contact kernel on a reference case file.

use crate::error::CliError;
use serde_json::{Map, Value, json};
use spherojam_core::contact::{Body, ContactOptions, contact};
use spherojam_core::{Ellipsoid, Quat, Vec3};
use std::path::PathBuf;

/// Arguments of `spherojam contact`.
#[derive(Debug, clap::Args)]
pub struct ContactArgs {
    /// Case file (`pw-spheroid-contact-cases/1`; only `id`, `k_e`, `A`, `B` are read; each body
    /// needs `r`, `q` and either `a`, `b` or `R`, `alpha`).
    cases: PathBuf,
    /// Output file (default: standard output). Written only when every case is valid.
    #[arg(short, long)]
    output: Option<PathBuf>,
}

fn field<'a>(obj: &'a Value, key: &str, ctx: &str) -> Result<&'a Value, CliError> {
    obj.get(key).ok_or_else(|| CliError::Input(format!("{ctx}: missing field `{key}`")))
}

fn number(obj: &Value, key: &str, ctx: &str) -> Result<f64, CliError> {
    let v = field(obj, key, ctx)?;
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(CliError::Input(format!("{ctx}: field `{key}` must be a finite number, got {v}"))),
    }
}

fn vector<const N: usize>(obj: &Value, key: &str, ctx: &str) -> Result<[f64; N], CliError> {
    let v = field(obj, key, ctx)?;
    let bad = || {
        CliError::Input(format!(
            "{ctx}: field `{key}` must be an array of {N} finite numbers, got {v}"
        ))
    };
    let arr = v.as_array().ok_or_else(bad)?;
    if arr.len() != N {
        return Err(bad());
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(arr) {
        *o = x.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?;
    }
    Ok(out)
}

fn body(case: &Value, key: &str, id: &str) -> Result<Body, CliError> {
    let ctx = format!("case {id}, body {key}");
    let b = field(case, key, &format!("case {id}"))?;
    if !b.is_object() {
        return Err(CliError::Input(format!("{ctx}: must be an object")));
    }
    let r = vector::<3>(b, "r", &ctx)?;
    let q = vector::<4>(b, "q", &ctx)?;
    let norm2: f64 = q.iter().map(|x| x * x).sum();
    if (norm2 - 1.0).abs() > 1e-6 {
        return Err(CliError::Input(format!(
            "{ctx}: field `q` must be a unit quaternion [w, x, y, z], its norm is {}",
            norm2.sqrt()
        )));
    }
    let shape = if b.get("a").is_some() || b.get("b").is_some() {
        let (sa, sb) = (number(b, "a", &ctx)?, number(b, "b", &ctx)?);
        Ellipsoid::from_semi_axes(sa, sb, sb)
    } else {
        Ellipsoid::spheroid(number(b, "R", &ctx)?, number(b, "alpha", &ctx)?)
    }
    .map_err(|e| CliError::Input(format!("{ctx}: {e}")))?;
    Ok(Body { pos: Vec3::from(r), quat: Quat::from_array(q).normalized(), shape })
}

fn vec_json(v: &Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// Evaluates one case; returns its `computed` object.
fn evaluate(case: &Value, index: usize) -> Result<(String, Value), CliError> {
    let id = match case.get("id") {
        Some(Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
        None => return Err(CliError::Input(format!("case #{index}: missing field `id`"))),
    };
    let k_e = number(case, "k_e", &format!("case {id}"))?;
    if k_e <= 0.0 {
        return Err(CliError::Input(format!("case {id}: field `k_e` must be > 0, got {k_e}")));
    }
    let a = body(case, "A", &id)?;
    let b = body(case, "B", &id)?;
    if (a.pos - b.pos).norm() == 0.0 {
        return Err(CliError::Input(format!(
            "case {id}: the centres of A and B coincide; the contact is undefined"
        )));
    }
    let c = contact(&a, &b, k_e, ContactOptions::default())
        .expect("a solve without rejection always returns a contact");
    let finite = [c.mu, c.lambda, c.energy].iter().all(|x| x.is_finite())
        && [c.contact_point(&a.pos), c.f_a, c.tau_a, c.f_b, c.tau_b]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()));
    if !finite {
        return Err(CliError::Input(format!(
            "case {id}: the contact overflows f64 (lengths or separation too extreme); keep sizes and distances within about 1e-100..1e100 of each other"
        )));
    }
    let computed = json!({
        "mu": c.mu,
        "lambda": c.lambda,
        "r_C": vec_json(&c.contact_point(&a.pos)),
        "V": c.energy,
        "f_A": vec_json(&c.f_a),
        "tau_A": vec_json(&c.tau_a),
        "f_B": vec_json(&c.f_b),
        "tau_B": vec_json(&c.tau_b),
    });
    Ok((id, computed))
}

/// Runs the command.
pub fn run(args: &ContactArgs) -> Result<(), CliError> {
    let text = std::fs::read_to_string(&args.cases)
        .map_err(|source| CliError::read(args.cases.clone(), source))?;
    let doc: Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{}: not valid JSON ({e})", args.cases.display())))?;
    let cases = doc.get("cases").and_then(Value::as_array).ok_or_else(|| {
        CliError::Input(format!("{}: missing array `cases`", args.cases.display()))
    })?;
    let mut out_cases = Vec::with_capacity(cases.len());
    for (i, case) in cases.iter().enumerate() {
        let (id, computed) = evaluate(case, i)?;
        let mut m = Map::new();
        m.insert("id".into(), Value::String(id));
        m.insert("computed".into(), computed);
        out_cases.push(Value::Object(m));
    }
    let suite = doc.get("suite").cloned().unwrap_or(Value::Null);
    let out = json!({ "suite": suite, "cases": out_cases });
    let text = serde_json::to_string_pretty(&out).expect("JSON of finite numbers");
    match &args.output {
        Some(path) => std::fs::write(path, text + "\n")
            .map_err(|source| CliError::write(path.clone(), source)),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}
