//! Fuzzy inference systems, Mamdani and Sugeno, evaluated as MATLAB's `evalfis` does.
//!
//! Mamdani: each rule's firing strength (AND/OR over its antecedents, `0` = don't care, a negative
//! index = NOT, times the rule weight) implies (min|prod) its consequent set sampled at
//! `num_samples` points of the output range; the sets aggregate (max|sum|probor) and the result is
//! defuzzified over those points: centroid is MATLAB's plain sum `Σ x μ / Σ μ`. Sugeno: the
//! weighted average (or sum) of the rules' constant or linear outputs. Where no rule fires, every
//! output is the middle of its range (MATLAB's behaviour) and [`NO_RULE_FIRED`] is flagged.
//!
//! What does not depend on the inputs — the sample points, each output set at those points — is
//! computed once, when the system is built; an evaluation allocates nothing.

use super::membership::MembershipFunction;

/// A flag bit: an input was outside its variable's range (it was evaluated as given).
pub const INPUT_OUT_OF_RANGE: u32 = 1;
/// A flag bit: no rule fired (or the aggregate set was empty); outputs are the middle of range.
pub const NO_RULE_FIRED: u32 = 2;
/// A flag bit: an input was NaN or infinite; outputs are the middle of range.
pub const INVALID_INPUT: u32 = 4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FisType {
    Mamdani,
    Sugeno,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AndMethod {
    Min,
    Prod,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrMethod {
    Max,
    Probor,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImpMethod {
    Min,
    Prod,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AggMethod {
    Max,
    Sum,
    Probor,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Defuzz {
    Centroid,
    Bisector,
    Mom,
    Lom,
    Som,
    Wtaver,
    Wtsum,
}

macro_rules! names {
    ($t:ty { $($v:ident => $s:literal),* $(,)? }) => {
        impl $t {
            pub fn name(&self) -> &'static str {
                match self { $(<$t>::$v => $s),* }
            }
            pub fn from_name(s: &str) -> Option<Self> {
                match s { $($s => Some(<$t>::$v),)* _ => None }
            }
            pub fn names() -> &'static [&'static str] {
                &[$($s),*]
            }
        }
    };
}

names!(FisType { Mamdani => "mamdani", Sugeno => "sugeno" });
names!(AndMethod { Min => "min", Prod => "prod" });
names!(OrMethod { Max => "max", Probor => "probor" });
names!(ImpMethod { Min => "min", Prod => "prod" });
names!(AggMethod { Max => "max", Sum => "sum", Probor => "probor" });
names!(Defuzz {
    Centroid => "centroid", Bisector => "bisector", Mom => "mom", Lom => "lom", Som => "som",
    Wtaver => "wtaver", Wtsum => "wtsum",
});

/// An input or output variable: name, range and membership functions.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub range: [f64; 2],
    pub mfs: Vec<MembershipFunction>,
}

/// A rule: per input an MF index (1-based; 0 = don't care; negative = NOT), per output likewise,
/// a weight in [0, 1], and AND (`true`) or OR connection.
#[derive(Clone, Debug, PartialEq)]
pub struct Rule {
    pub antecedent: Vec<i32>,
    pub consequent: Vec<i32>,
    pub weight: f64,
    pub and: bool,
}

/// The stated system (what a `.fis` file holds).
#[derive(Clone, Debug, PartialEq)]
pub struct FisSpec {
    pub name: String,
    pub kind: FisType,
    pub and_method: AndMethod,
    pub or_method: OrMethod,
    pub imp_method: ImpMethod,
    pub agg_method: AggMethod,
    pub defuzz: Defuzz,
    /// Points at which Mamdani output sets are sampled (MATLAB: 101).
    pub num_samples: usize,
    pub inputs: Vec<Variable>,
    pub outputs: Vec<Variable>,
    pub rules: Vec<Rule>,
}

/// A built, validated system, ready to evaluate.
#[derive(Clone, Debug)]
pub struct FuzzySystem {
    spec: FisSpec,
    /// Offset of input `i`'s first MF in the flat fuzzified-input buffer.
    in_offset: Vec<usize>,
    n_in_mfs: usize,
    /// Mamdani: per output, per MF, the MF sampled at the output's points; complements follow
    /// the MFs (index `n_mfs + k` is NOT of MF `k`).
    tables: Vec<Vec<f64>>,
    /// Mamdani: per output, its sample points.
    samples: Vec<Vec<f64>>,
}

/// Scratch space for [`FuzzySystem::evaluate`] (make one per system, reuse it).
#[derive(Clone, Debug)]
pub struct Workspace {
    mu: Vec<f64>,
    firing: Vec<f64>,
    agg: Vec<f64>,
}

impl FuzzySystem {
    /// Validate and build. Errors say which variable, MF or rule is wrong.
    pub fn new(spec: FisSpec) -> Result<FuzzySystem, String> {
        validate(&spec)?;
        let mut in_offset = Vec::with_capacity(spec.inputs.len());
        let mut n = 0;
        for v in &spec.inputs {
            in_offset.push(n);
            n += v.mfs.len();
        }
        let (mut tables, mut samples) = (Vec::new(), Vec::new());
        if spec.kind == FisType::Mamdani {
            let ns = spec.num_samples;
            for out in &spec.outputs {
                let [lo, hi] = out.range;
                let step = (hi - lo) / (ns as f64 - 1.0);
                let xs: Vec<f64> = (0..ns).map(|k| lo + step * k as f64).collect();
                let nm = out.mfs.len();
                let mut t = vec![0.0; 2 * nm * ns];
                for (m, mf) in out.mfs.iter().enumerate() {
                    for (k, &x) in xs.iter().enumerate() {
                        let v = mf.eval(x);
                        t[m * ns + k] = v;
                        t[(nm + m) * ns + k] = 1.0 - v;
                    }
                }
                tables.push(t);
                samples.push(xs);
            }
        }
        Ok(FuzzySystem {
            spec,
            in_offset,
            n_in_mfs: n,
            tables,
            samples,
        })
    }

    pub fn spec(&self) -> &FisSpec {
        &self.spec
    }

    pub fn n_inputs(&self) -> usize {
        self.spec.inputs.len()
    }

    pub fn n_outputs(&self) -> usize {
        self.spec.outputs.len()
    }

    pub fn workspace(&self) -> Workspace {
        Workspace {
            mu: vec![0.0; self.n_in_mfs],
            firing: vec![0.0; self.spec.rules.len()],
            agg: vec![0.0; self.spec.num_samples],
        }
    }

    /// Evaluate at `x` (one value per input) into `out` (one per output); returns the flag bits.
    pub fn evaluate(&self, x: &[f64], out: &mut [f64], ws: &mut Workspace) -> u32 {
        let spec = &self.spec;
        assert_eq!(x.len(), spec.inputs.len(), "x: one value per input");
        assert_eq!(out.len(), spec.outputs.len(), "out: one value per output");
        let mut flags = 0;
        for (i, v) in spec.inputs.iter().enumerate() {
            let xi = x[i];
            if !xi.is_finite() {
                self.mid_range(out);
                return INVALID_INPUT;
            }
            if xi < v.range[0] || xi > v.range[1] {
                flags |= INPUT_OUT_OF_RANGE;
            }
            let o = self.in_offset[i];
            for (k, mf) in v.mfs.iter().enumerate() {
                ws.mu[o + k] = mf.eval(xi);
            }
        }
        let mut total = 0.0;
        for (r, rule) in spec.rules.iter().enumerate() {
            let mut acc: f64 = if rule.and { 1.0 } else { 0.0 };
            for (i, &idx) in rule.antecedent.iter().enumerate() {
                if idx == 0 {
                    continue; // don't care: 1 under AND, 0 under OR — neutral either way
                }
                let mu = ws.mu[self.in_offset[i] + (idx.unsigned_abs() as usize - 1)];
                let mu = if idx < 0 { 1.0 - mu } else { mu };
                acc = match (rule.and, spec.and_method, spec.or_method) {
                    (true, AndMethod::Min, _) => acc.min(mu),
                    (true, AndMethod::Prod, _) => acc * mu,
                    (false, _, OrMethod::Max) => acc.max(mu),
                    (false, _, OrMethod::Probor) => acc + mu - acc * mu,
                };
            }
            let w = acc * rule.weight;
            ws.firing[r] = w;
            total += w;
        }
        if total == 0.0 {
            self.mid_range(out);
            return flags | NO_RULE_FIRED;
        }
        for o in 0..spec.outputs.len() {
            let ok = match spec.kind {
                FisType::Mamdani => self.mamdani_output(o, ws),
                FisType::Sugeno => Some(self.sugeno_output(o, x, &ws.firing, total)),
            };
            match ok {
                Some(v) => out[o] = v,
                None => {
                    let [lo, hi] = spec.outputs[o].range;
                    out[o] = 0.5 * (lo + hi);
                    flags |= NO_RULE_FIRED;
                }
            }
        }
        flags
    }

    fn mid_range(&self, out: &mut [f64]) {
        for (o, v) in out.iter_mut().zip(&self.spec.outputs) {
            *o = 0.5 * (v.range[0] + v.range[1]);
        }
    }

    /// Aggregate and defuzzify output `o`; `None` when the aggregate set is empty.
    fn mamdani_output(&self, o: usize, ws: &mut Workspace) -> Option<f64> {
        let spec = &self.spec;
        let ns = spec.num_samples;
        let nm = spec.outputs[o].mfs.len();
        let table = &self.tables[o];
        let agg = &mut ws.agg[..ns];
        agg.fill(0.0);
        for (r, rule) in spec.rules.iter().enumerate() {
            let w = ws.firing[r];
            let idx = rule.consequent[o];
            // A rule that does not fire, or does not speak of this output, adds nothing under
            // any implication and aggregation method.
            if w == 0.0 || idx == 0 {
                continue;
            }
            let m = if idx > 0 {
                idx as usize - 1
            } else {
                nm + (-idx) as usize - 1
            };
            let set = &table[m * ns..(m + 1) * ns];
            match (spec.imp_method, spec.agg_method) {
                (ImpMethod::Min, AggMethod::Max) => {
                    for (a, &t) in agg.iter_mut().zip(set) {
                        *a = a.max(t.min(w));
                    }
                }
                (imp, agg_m) => {
                    for (a, &t) in agg.iter_mut().zip(set) {
                        let v = match imp {
                            ImpMethod::Min => t.min(w),
                            ImpMethod::Prod => t * w,
                        };
                        *a = match agg_m {
                            AggMethod::Max => a.max(v),
                            AggMethod::Sum => *a + v,
                            AggMethod::Probor => *a + v - *a * v,
                        };
                    }
                }
            }
        }
        defuzzify(spec.defuzz, &self.samples[o], agg)
    }

    fn sugeno_output(&self, o: usize, x: &[f64], firing: &[f64], total: f64) -> f64 {
        let spec = &self.spec;
        let mut sum = 0.0;
        for (r, rule) in spec.rules.iter().enumerate() {
            let idx = rule.consequent[o];
            if idx > 0 {
                sum += firing[r] * spec.outputs[o].mfs[idx as usize - 1].sugeno(x);
            }
        }
        match spec.defuzz {
            Defuzz::Wtsum => sum,
            _ => sum / total,
        }
    }

    /// The aggregated output set of output `o` at `x` (for plots): `(points, μ)`; Mamdani only.
    pub fn aggregate(&self, x: &[f64], o: usize) -> Option<(Vec<f64>, Vec<f64>)> {
        if self.spec.kind != FisType::Mamdani {
            return None;
        }
        let mut ws = self.workspace();
        let mut out = vec![0.0; self.n_outputs()];
        let flags = self.evaluate(x, &mut out, &mut ws);
        if flags & INVALID_INPUT != 0 || ws.firing.iter().all(|&w| w == 0.0) {
            ws.agg.fill(0.0);
        } else {
            // The workspace holds the last output's set: aggregate output `o` again.
            self.mamdani_output(o, &mut ws);
        }
        Some((self.samples[o].clone(), ws.agg.clone()))
    }
}

/// MATLAB's defuzzification of `mu` sampled at the evenly spaced points `xs`.
pub fn defuzzify(method: Defuzz, xs: &[f64], mu: &[f64]) -> Option<f64> {
    let total: f64 = mu.iter().sum();
    if total == 0.0 {
        return None;
    }
    let n = xs.len();
    match method {
        Defuzz::Centroid | Defuzz::Wtaver | Defuzz::Wtsum => {
            let mut s = 0.0;
            for (x, m) in xs.iter().zip(mu) {
                s += x * m;
            }
            Some(s / total)
        }
        Defuzz::Bisector => {
            let mut acc = 0.0;
            for k in 0..n {
                acc += mu[k];
                if acc >= total / 2.0 {
                    return Some(xs[k]);
                }
            }
            Some(xs[n - 1])
        }
        Defuzz::Mom | Defuzz::Som | Defuzz::Lom => {
            let peak = mu.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let (lo, step) = (xs[0], if n > 1 { xs[1] - xs[0] } else { 0.0 });
            let mut count = 0usize;
            let mut index_sum = 0usize;
            let (mut best_small, mut best_large) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut small, mut large) = (xs[0], xs[0]);
            for k in 0..n {
                if mu[k] == peak {
                    count += 1;
                    index_sum += k;
                    let d = xs[k].abs();
                    if d < best_small {
                        best_small = d;
                        small = xs[k];
                    }
                    if d > best_large {
                        best_large = d;
                        large = xs[k];
                    }
                }
            }
            Some(match method {
                Defuzz::Mom => lo + step * index_sum as f64 / count as f64,
                Defuzz::Som => small,
                _ => large,
            })
        }
    }
}

fn validate(spec: &FisSpec) -> Result<(), String> {
    if spec.inputs.is_empty() {
        return Err("a fuzzy system needs at least one input".into());
    }
    if spec.outputs.is_empty() {
        return Err("a fuzzy system needs at least one output".into());
    }
    if spec.num_samples < 2 {
        return Err(format!(
            "NumSamplePoints must be at least 2, got {}",
            spec.num_samples
        ));
    }
    let n_in = spec.inputs.len();
    for (label, vars, is_out) in [
        ("Input", &spec.inputs, false),
        ("Output", &spec.outputs, true),
    ] {
        for (i, v) in vars.iter().enumerate() {
            let at = format!("{label}{} '{}'", i + 1, v.name);
            let [lo, hi] = v.range;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!(
                    "{at}: Range must be [lo hi] with lo < hi, got [{lo} {hi}]"
                ));
            }
            if v.mfs.is_empty() {
                return Err(format!("{at}: needs at least one membership function"));
            }
            for (k, mf) in v.mfs.iter().enumerate() {
                let at = format!("{at} MF{} '{}'", k + 1, mf.name);
                let sugeno_out = is_out && spec.kind == FisType::Sugeno;
                if mf.kind.is_sugeno_output() != sugeno_out {
                    return Err(if sugeno_out {
                        format!(
                            "{at}: a Sugeno output needs 'constant' or 'linear', got '{}'",
                            mf.kind
                        )
                    } else {
                        format!("{at}: '{}' is only for Sugeno outputs", mf.kind)
                    });
                }
                mf.check(n_in).map_err(|e| format!("{at}: {e}"))?;
            }
        }
    }
    if spec.kind == FisType::Sugeno {
        if !matches!(spec.defuzz, Defuzz::Wtaver | Defuzz::Wtsum) {
            return Err(format!(
                "DefuzzMethod '{}' is not for Sugeno systems (use wtaver or wtsum)",
                spec.defuzz.name()
            ));
        }
    } else if matches!(spec.defuzz, Defuzz::Wtaver | Defuzz::Wtsum) {
        return Err(format!(
            "DefuzzMethod '{}' is only for Sugeno systems",
            spec.defuzz.name()
        ));
    }
    for (r, rule) in spec.rules.iter().enumerate() {
        let at = format!("rule {}", r + 1);
        if rule.antecedent.len() != n_in || rule.consequent.len() != spec.outputs.len() {
            return Err(format!(
                "{at}: expected {} input and {} output indices, got {} and {}",
                n_in,
                spec.outputs.len(),
                rule.antecedent.len(),
                rule.consequent.len()
            ));
        }
        for (label, idx, vars) in [
            ("input", &rule.antecedent, &spec.inputs),
            ("output", &rule.consequent, &spec.outputs),
        ] {
            for (i, (&k, v)) in idx.iter().zip(vars.iter()).enumerate() {
                if k.unsigned_abs() as usize > v.mfs.len() {
                    return Err(format!(
                        "{at}: {label} {} ('{}') has {} membership functions, the rule names MF {k}",
                        i + 1,
                        v.name,
                        v.mfs.len()
                    ));
                }
                if spec.kind == FisType::Sugeno && label == "output" && k < 0 {
                    return Err(format!("{at}: NOT is not allowed on a Sugeno output"));
                }
            }
        }
        if !(rule.weight.is_finite() && (0.0..=1.0).contains(&rule.weight)) {
            return Err(format!(
                "{at}: weight must be in [0, 1], got {}",
                rule.weight
            ));
        }
    }
    Ok(())
}
