//! MATLAB's `.fis` text format: `[System]`, `[InputN]`, `[OutputN]`, `[Rules]`.
//!
//! Reading is strict: an unknown section, key or MF type, a wrong parameter count, a rule naming a
//! missing MF, or counts that disagree is an error naming the line. Writing follows MATLAB's
//! layout, with numbers in the shortest form that reads back to the same value, so a written file
//! reads back to the identical system. `NumSamplePoints` (aanexo's extension; MATLAB keeps it in
//! the FIS object) is written only when it is not MATLAB's default 101.

use super::membership::{MembershipFunction, MfKind};
use super::system::{
    AggMethod, AndMethod, Defuzz, FisSpec, FisType, ImpMethod, OrMethod, Rule, Variable,
};
use std::fmt::Write;

pub const DEFAULT_SAMPLES: usize = 101;

struct Line<'a> {
    no: usize,
    text: &'a str,
}

fn fail<T>(line: usize, msg: impl AsRef<str>) -> Result<T, String> {
    Err(format!("line {line}: {}", msg.as_ref()))
}

fn unquote(v: &str, line: usize) -> Result<String, String> {
    let v = v.trim();
    if v.len() >= 2 && v.starts_with('\'') && v.ends_with('\'') {
        Ok(v[1..v.len() - 1].to_string())
    } else {
        fail(
            line,
            format!("expected a quoted string like 'name', got {v}"),
        )
    }
}

fn numbers(v: &str, line: usize) -> Result<Vec<f64>, String> {
    let v = v.trim();
    let inner = v
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .ok_or_else(|| format!("line {line}: expected numbers in brackets like [0 1], got {v}"))?;
    inner
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| format!("line {line}: '{s}' is not a number"))
        })
        .collect()
}

fn integer(v: &str, line: usize, key: &str) -> Result<usize, String> {
    v.trim().parse::<usize>().map_err(|_| {
        format!(
            "line {line}: {key} must be a whole number, got {}",
            v.trim()
        )
    })
}

fn method<T>(
    v: &str,
    line: usize,
    key: &str,
    parse: fn(&str) -> Option<T>,
    names: &[&str],
) -> Result<T, String> {
    let name = unquote(v, line)?;
    parse(&name).ok_or_else(|| {
        format!(
            "line {line}: {key} '{name}' is not supported (expected one of: {})",
            names.join(", ")
        )
    })
}

/// Parse `.fis` text.
pub fn parse(text: &str) -> Result<FisSpec, String> {
    // Group the lines into sections.
    let mut sections: Vec<(Line, Vec<Line>)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let t = raw.trim();
        if t.is_empty() || t.starts_with('%') || t.starts_with('#') {
            continue;
        }
        let line = Line { no: i + 1, text: t };
        if t.starts_with('[') && t.ends_with(']') && !t.contains('=') {
            sections.push((line, Vec::new()));
        } else if let Some(last) = sections.last_mut() {
            last.1.push(line);
        } else {
            return fail(i + 1, "expected a section header such as [System]");
        }
    }
    let mut system: Option<&(Line, Vec<Line>)> = None;
    let mut inputs: Vec<(usize, &(Line, Vec<Line>))> = Vec::new();
    let mut outputs: Vec<(usize, &(Line, Vec<Line>))> = Vec::new();
    let mut rules: Option<&(Line, Vec<Line>)> = None;
    for sec in &sections {
        let head = &sec.0;
        let name = &head.text[1..head.text.len() - 1];
        if name == "System" {
            if system.is_some() {
                return fail(head.no, "a second [System] section");
            }
            system = Some(sec);
        } else if name == "Rules" {
            if rules.is_some() {
                return fail(head.no, "a second [Rules] section");
            }
            rules = Some(sec);
        } else if let Some(n) = name.strip_prefix("Input") {
            inputs.push((integer(n, head.no, "the input number")?, sec));
        } else if let Some(n) = name.strip_prefix("Output") {
            outputs.push((integer(n, head.no, "the output number")?, sec));
        } else {
            return fail(
                head.no,
                format!(
                    "unknown section [{name}] (expected [System], [InputN], [OutputN] or [Rules])"
                ),
            );
        }
    }
    let Some(system) = system else {
        return Err("no [System] section".into());
    };
    let sys_line = system.0.no;
    let mut name = None;
    let mut kind = FisType::Mamdani;
    let mut kind_given = false;
    let (mut n_in, mut n_out, mut n_rules) = (None, None, None);
    let (mut and_m, mut or_m, mut imp_m, mut agg_m, mut defuzz) = (None, None, None, None, None);
    let mut num_samples = DEFAULT_SAMPLES;
    for l in &system.1 {
        let (k, v) = key_value(l)?;
        match k {
            "Name" => name = Some(unquote(v, l.no)?),
            "Type" => {
                let t = unquote(v, l.no)?;
                kind = FisType::from_name(&t).ok_or_else(|| {
                    format!(
                        "line {}: Type '{t}' is not supported (expected 'mamdani' or 'sugeno')",
                        l.no
                    )
                })?;
                kind_given = true;
            }
            "Version" => {}
            "NumInputs" => n_in = Some(integer(v, l.no, k)?),
            "NumOutputs" => n_out = Some(integer(v, l.no, k)?),
            "NumRules" => n_rules = Some(integer(v, l.no, k)?),
            "AndMethod" => {
                and_m = Some(method(
                    v,
                    l.no,
                    k,
                    AndMethod::from_name,
                    AndMethod::names(),
                )?)
            }
            "OrMethod" => or_m = Some(method(v, l.no, k, OrMethod::from_name, OrMethod::names())?),
            "ImpMethod" => {
                imp_m = Some(method(
                    v,
                    l.no,
                    k,
                    ImpMethod::from_name,
                    ImpMethod::names(),
                )?)
            }
            "AggMethod" => {
                agg_m = Some(method(
                    v,
                    l.no,
                    k,
                    AggMethod::from_name,
                    AggMethod::names(),
                )?)
            }
            "DefuzzMethod" => {
                defuzz = Some(method(v, l.no, k, Defuzz::from_name, Defuzz::names())?)
            }
            "NumSamplePoints" => num_samples = integer(v, l.no, k)?,
            _ => return fail(l.no, format!("unknown key '{k}' in [System]")),
        }
    }
    if !kind_given {
        return fail(sys_line, "[System] has no Type");
    }
    let sugeno = kind == FisType::Sugeno;
    let and_method = and_m.unwrap_or(if sugeno {
        AndMethod::Prod
    } else {
        AndMethod::Min
    });
    let or_method = or_m.unwrap_or(if sugeno {
        OrMethod::Probor
    } else {
        OrMethod::Max
    });
    let imp_method = imp_m.unwrap_or(if sugeno {
        ImpMethod::Prod
    } else {
        ImpMethod::Min
    });
    let agg_method = agg_m.unwrap_or(if sugeno {
        AggMethod::Sum
    } else {
        AggMethod::Max
    });
    let defuzz = defuzz.unwrap_or(if sugeno {
        Defuzz::Wtaver
    } else {
        Defuzz::Centroid
    });

    let n_inputs_declared =
        n_in.ok_or_else(|| format!("line {sys_line}: [System] has no NumInputs"))?;
    let read_vars = |secs: &mut Vec<(usize, &(Line, Vec<Line>))>,
                     label: &str,
                     declared: usize,
                     n_inputs: usize|
     -> Result<Vec<Variable>, String> {
        secs.sort_by_key(|(n, _)| *n);
        if secs.len() != declared {
            return fail(
                sys_line,
                format!(
                    "Num{label}s={declared} but the file has {} [{label}N] sections",
                    secs.len()
                ),
            );
        }
        let mut out = Vec::new();
        for (k, (n, sec)) in secs.iter().enumerate() {
            if *n != k + 1 {
                return fail(
                    sec.0.no,
                    format!("expected [{label}{}], got [{label}{n}]", k + 1),
                );
            }
            out.push(read_variable(sec, n_inputs)?);
        }
        Ok(out)
    };
    let inputs = read_vars(&mut inputs, "Input", n_inputs_declared, n_inputs_declared)?;
    let n_out_declared =
        n_out.ok_or_else(|| format!("line {sys_line}: [System] has no NumOutputs"))?;
    let outputs = read_vars(&mut outputs, "Output", n_out_declared, n_inputs_declared)?;

    let mut rule_list = Vec::new();
    if let Some(sec) = rules {
        for l in &sec.1 {
            rule_list.push(parse_rule(l, &inputs, &outputs)?);
        }
    }
    let declared = n_rules.unwrap_or(rule_list.len());
    if declared != rule_list.len() {
        return fail(
            sys_line,
            format!(
                "NumRules={declared} but [Rules] has {} rules",
                rule_list.len()
            ),
        );
    }
    Ok(FisSpec {
        name: name.unwrap_or_else(|| "fis".into()),
        kind,
        and_method,
        or_method,
        imp_method,
        agg_method,
        defuzz,
        num_samples,
        inputs,
        outputs,
        rules: rule_list,
    })
}

fn key_value<'a>(l: &Line<'a>) -> Result<(&'a str, &'a str), String> {
    match l.text.split_once('=') {
        Some((k, v)) => Ok((k.trim(), v.trim())),
        None => fail(l.no, format!("expected Key=value, got {}", l.text)),
    }
}

fn read_variable(sec: &(Line, Vec<Line>), n_inputs: usize) -> Result<Variable, String> {
    let (head, lines) = sec;
    let (mut name, mut range, mut num_mfs) = (None, None, None);
    let mut mfs: Vec<(usize, usize, MembershipFunction)> = Vec::new();
    for l in lines {
        let (k, v) = key_value(l)?;
        match k {
            "Name" => name = Some(unquote(v, l.no)?),
            "Range" => {
                let r = numbers(v, l.no)?;
                if r.len() != 2 {
                    return fail(l.no, format!("Range needs 2 numbers, got {}", r.len()));
                }
                range = Some([r[0], r[1]]);
            }
            "NumMFs" => num_mfs = Some(integer(v, l.no, k)?),
            _ if k.starts_with("MF") => {
                let idx = integer(&k[2..], l.no, "the MF number")?;
                mfs.push((idx, l.no, parse_mf(v, l.no, n_inputs)?));
            }
            _ => return fail(l.no, format!("unknown key '{k}' in {}", head.text)),
        }
    }
    let name = name.ok_or_else(|| format!("line {}: {} has no Name", head.no, head.text))?;
    let range = range.ok_or_else(|| format!("line {}: {} has no Range", head.no, head.text))?;
    let num = num_mfs.unwrap_or(mfs.len());
    if num != mfs.len() {
        return fail(
            head.no,
            format!(
                "{}: NumMFs={num} but {} MF lines follow",
                head.text,
                mfs.len()
            ),
        );
    }
    let mut out = Vec::with_capacity(mfs.len());
    for (k, (idx, no, mf)) in mfs.into_iter().enumerate() {
        if idx != k + 1 {
            return fail(no, format!("expected MF{}, got MF{idx}", k + 1));
        }
        out.push(mf);
    }
    Ok(Variable {
        name,
        range,
        mfs: out,
    })
}

/// `'name':'type',[p1 p2 …]`
fn parse_mf(v: &str, line: usize, n_inputs: usize) -> Result<MembershipFunction, String> {
    let bad = || format!("line {line}: expected 'name':'type',[params], got {v}");
    let (label, rest) = v.split_once(':').ok_or_else(bad)?;
    let (kind, params) = rest.split_once(',').ok_or_else(bad)?;
    let name = unquote(label, line)?;
    let kind_name = unquote(kind, line)?;
    let kind = MfKind::from_name(&kind_name).ok_or_else(|| {
        format!(
            "line {line}: unknown membership function type '{kind_name}' (expected one of: {})",
            MfKind::ALL
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    let params = numbers(params, line)?;
    let want = kind.param_count(n_inputs);
    if params.len() != want {
        return fail(
            line,
            format!("{kind_name} takes {want} parameters, got {}", params.len()),
        );
    }
    Ok(MembershipFunction { name, kind, params })
}

/// `a1 a2 …, c1 c2 … (weight) : connection`
fn parse_rule(l: &Line, inputs: &[Variable], outputs: &[Variable]) -> Result<Rule, String> {
    let (n_in, n_out) = (inputs.len(), outputs.len());
    let t = l.text;
    let bad = |why: &str| {
        format!(
            "line {}: {why} in rule '{t}' (expected 'i1 i2, o1 (w) : c')",
            l.no
        )
    };
    let (lhs, conn) = t.rsplit_once(':').ok_or_else(|| bad("no ': connection'"))?;
    let and = match conn.trim() {
        "1" => true,
        "2" => false,
        c => return Err(bad(&format!("connection '{c}' is not 1 (AND) or 2 (OR)"))),
    };
    let (idx, weight) = lhs.rsplit_once('(').ok_or_else(|| bad("no '(weight)'"))?;
    let weight = weight
        .trim()
        .strip_suffix(')')
        .ok_or_else(|| bad("unclosed '(weight'"))?
        .trim()
        .parse::<f64>()
        .map_err(|_| bad("weight is not a number"))?;
    let (ante, cons) = idx
        .split_once(',')
        .ok_or_else(|| bad("no ',' between inputs and outputs"))?;
    let ints = |s: &str| -> Result<Vec<i32>, String> {
        s.split_whitespace()
            .map(|p| {
                p.parse::<i32>()
                    .map_err(|_| bad(&format!("'{p}' is not an MF index")))
            })
            .collect()
    };
    let (antecedent, consequent) = (ints(ante)?, ints(cons)?);
    if antecedent.len() != n_in {
        return Err(bad(&format!(
            "{} input indices for {n_in} inputs",
            antecedent.len()
        )));
    }
    if consequent.len() != n_out {
        return Err(bad(&format!(
            "{} output indices for {n_out} outputs",
            consequent.len()
        )));
    }
    for (label, idx, vars) in [
        ("input", &antecedent, inputs),
        ("output", &consequent, outputs),
    ] {
        for (k, (&m, v)) in idx.iter().zip(vars).enumerate() {
            if m.unsigned_abs() as usize > v.mfs.len() {
                return Err(bad(&format!(
                    "{label} {} ('{}') has {} membership functions, not {}",
                    k + 1,
                    v.name,
                    v.mfs.len(),
                    m.abs()
                )));
            }
        }
    }
    Ok(Rule {
        antecedent,
        consequent,
        weight,
        and,
    })
}

fn num(x: f64) -> String {
    // Shortest text that reads back to the same double (MATLAB reads it too).
    format!("{x}")
}

fn nums(v: &[f64]) -> String {
    v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" ")
}

/// Write `.fis` text in MATLAB's layout.
pub fn write(spec: &FisSpec) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "[System]");
    let _ = writeln!(s, "Name='{}'", spec.name);
    let _ = writeln!(s, "Type='{}'", spec.kind.name());
    let _ = writeln!(s, "Version=2.0");
    let _ = writeln!(s, "NumInputs={}", spec.inputs.len());
    let _ = writeln!(s, "NumOutputs={}", spec.outputs.len());
    let _ = writeln!(s, "NumRules={}", spec.rules.len());
    let _ = writeln!(s, "AndMethod='{}'", spec.and_method.name());
    let _ = writeln!(s, "OrMethod='{}'", spec.or_method.name());
    let _ = writeln!(s, "ImpMethod='{}'", spec.imp_method.name());
    let _ = writeln!(s, "AggMethod='{}'", spec.agg_method.name());
    let _ = writeln!(s, "DefuzzMethod='{}'", spec.defuzz.name());
    if spec.num_samples != DEFAULT_SAMPLES {
        let _ = writeln!(s, "NumSamplePoints={}", spec.num_samples);
    }
    for (label, vars) in [("Input", &spec.inputs), ("Output", &spec.outputs)] {
        for (i, v) in vars.iter().enumerate() {
            let _ = writeln!(s, "\n[{label}{}]", i + 1);
            let _ = writeln!(s, "Name='{}'", v.name);
            let _ = writeln!(s, "Range=[{}]", nums(&v.range));
            let _ = writeln!(s, "NumMFs={}", v.mfs.len());
            for (k, mf) in v.mfs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "MF{}='{}':'{}',[{}]",
                    k + 1,
                    mf.name,
                    mf.kind.name(),
                    nums(&mf.params)
                );
            }
        }
    }
    let _ = writeln!(s, "\n[Rules]");
    for r in &spec.rules {
        let a = r
            .antecedent
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(" ");
        let c = r
            .consequent
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(" ");
        let _ = writeln!(
            s,
            "{a}, {c} ({}) : {}",
            num(r.weight),
            if r.and { 1 } else { 2 }
        );
    }
    s
}
