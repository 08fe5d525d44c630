//! MATLAB's membership functions, with MATLAB's edge behaviour (Fuzzy Logic Toolbox definitions;
//! e.g. `trapmf` shoulders `[0 0 20 40]` are allowed, `smf`/`zmf` with `a ≥ b` are steps).

use std::fmt;

/// The membership-function types of MATLAB's Fuzzy Logic Toolbox (type-1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MfKind {
    Trimf,
    Trapmf,
    Gaussmf,
    Gauss2mf,
    Gbellmf,
    Sigmf,
    Dsigmf,
    Psigmf,
    Zmf,
    Smf,
    Pimf,
    Linzmf,
    Linsmf,
    /// Sugeno output: `[c]`.
    Constant,
    /// Sugeno output: `[a1 … an c]`, `a·x + c`.
    Linear,
}

impl MfKind {
    pub const ALL: [MfKind; 15] = [
        MfKind::Trimf,
        MfKind::Trapmf,
        MfKind::Gaussmf,
        MfKind::Gauss2mf,
        MfKind::Gbellmf,
        MfKind::Sigmf,
        MfKind::Dsigmf,
        MfKind::Psigmf,
        MfKind::Zmf,
        MfKind::Smf,
        MfKind::Pimf,
        MfKind::Linzmf,
        MfKind::Linsmf,
        MfKind::Constant,
        MfKind::Linear,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            MfKind::Trimf => "trimf",
            MfKind::Trapmf => "trapmf",
            MfKind::Gaussmf => "gaussmf",
            MfKind::Gauss2mf => "gauss2mf",
            MfKind::Gbellmf => "gbellmf",
            MfKind::Sigmf => "sigmf",
            MfKind::Dsigmf => "dsigmf",
            MfKind::Psigmf => "psigmf",
            MfKind::Zmf => "zmf",
            MfKind::Smf => "smf",
            MfKind::Pimf => "pimf",
            MfKind::Linzmf => "linzmf",
            MfKind::Linsmf => "linsmf",
            MfKind::Constant => "constant",
            MfKind::Linear => "linear",
        }
    }

    pub fn from_name(s: &str) -> Option<MfKind> {
        MfKind::ALL.iter().copied().find(|k| k.name() == s)
    }

    /// Number of parameters; `n_inputs` matters only for `linear`.
    pub fn param_count(&self, n_inputs: usize) -> usize {
        match self {
            MfKind::Constant => 1,
            MfKind::Gaussmf | MfKind::Sigmf | MfKind::Zmf | MfKind::Smf => 2,
            MfKind::Linzmf | MfKind::Linsmf => 2,
            MfKind::Trimf | MfKind::Gbellmf => 3,
            MfKind::Trapmf | MfKind::Gauss2mf | MfKind::Dsigmf | MfKind::Psigmf | MfKind::Pimf => 4,
            MfKind::Linear => n_inputs + 1,
        }
    }

    /// Whether this type belongs on a Sugeno output (and only there).
    pub fn is_sugeno_output(&self) -> bool {
        matches!(self, MfKind::Constant | MfKind::Linear)
    }
}

impl fmt::Display for MfKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A named membership function with its parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct MembershipFunction {
    pub name: String,
    pub kind: MfKind,
    pub params: Vec<f64>,
}

impl MembershipFunction {
    /// Check the parameters as MATLAB does (count, order, non-zero widths); `Err` says why.
    pub fn check(&self, n_inputs: usize) -> Result<(), String> {
        let want = self.kind.param_count(n_inputs);
        let p = &self.params;
        if p.len() != want {
            return Err(format!(
                "{} takes {want} parameters, got {}",
                self.kind,
                p.len()
            ));
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "{} parameters must be finite, got {p:?}",
                self.kind
            ));
        }
        let ordered = |v: &[f64]| v.windows(2).all(|w| w[0] <= w[1]);
        let bad = match self.kind {
            MfKind::Trimf if !ordered(p) => Some("needs a <= b <= c"),
            MfKind::Trapmf if !ordered(p) => Some("needs a <= b <= c <= d"),
            MfKind::Linzmf | MfKind::Linsmf if p[0] > p[1] => Some("needs a <= b"),
            MfKind::Gaussmf if p[0] == 0.0 => Some("needs sigma != 0"),
            MfKind::Gauss2mf if p[0] == 0.0 || p[2] == 0.0 => Some("needs sigma1, sigma2 != 0"),
            MfKind::Gbellmf if p[0] == 0.0 => Some("needs a != 0"),
            _ => None,
        };
        match bad {
            Some(why) => Err(format!("{} {why}, got {p:?}", self.kind)),
            None => Ok(()),
        }
    }

    /// Membership of `x` (input-type functions; for `constant`/`linear` use [`Self::sugeno`]).
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        eval(self.kind, &self.params, x)
    }

    /// The value of a Sugeno output function at the inputs `x`.
    #[inline]
    pub fn sugeno(&self, x: &[f64]) -> f64 {
        match self.kind {
            MfKind::Constant => self.params[0],
            MfKind::Linear => {
                let n = x.len();
                let mut s = self.params[n];
                for (a, xi) in self.params[..n].iter().zip(x) {
                    s += a * xi;
                }
                s
            }
            k => eval(k, &self.params, x.first().copied().unwrap_or(0.0)),
        }
    }
}

#[inline(always)]
fn step(cond: bool) -> f64 {
    if cond {
        1.0
    } else {
        0.0
    }
}

#[inline(always)]
fn sig(a: f64, c: f64, x: f64) -> f64 {
    1.0 / (1.0 + (-a * (x - c)).exp())
}

#[inline(always)]
fn smf(a: f64, b: f64, x: f64) -> f64 {
    if a >= b {
        return step(x >= (a + b) / 2.0);
    }
    if x <= a {
        0.0
    } else if x <= (a + b) / 2.0 {
        let t = (x - a) / (b - a);
        2.0 * t * t
    } else if x <= b {
        let t = (b - x) / (b - a);
        1.0 - 2.0 * t * t
    } else {
        1.0
    }
}

#[inline(always)]
fn zmf(a: f64, b: f64, x: f64) -> f64 {
    if a >= b {
        return step(x <= (a + b) / 2.0);
    }
    if x <= a {
        1.0
    } else if x <= (a + b) / 2.0 {
        let t = (x - a) / (b - a);
        1.0 - 2.0 * t * t
    } else if x <= b {
        let t = (b - x) / (b - a);
        2.0 * t * t
    } else {
        0.0
    }
}

/// Evaluate a membership function of `kind` with `p` (already checked) at `x`.
#[inline]
pub fn eval(kind: MfKind, p: &[f64], x: f64) -> f64 {
    match kind {
        MfKind::Trimf => {
            let (a, b, c) = (p[0], p[1], p[2]);
            if x == b {
                1.0
            } else if x <= a || x >= c {
                0.0
            } else if x < b {
                (x - a) / (b - a)
            } else {
                (c - x) / (c - b)
            }
        }
        MfKind::Trapmf => {
            let (a, b, c, d) = (p[0], p[1], p[2], p[3]);
            let y1 = if x >= b {
                1.0
            } else if x < a {
                0.0
            } else {
                (x - a) / (b - a)
            };
            let y2 = if x <= c {
                1.0
            } else if x > d {
                0.0
            } else {
                (d - x) / (d - c)
            };
            y1.min(y2)
        }
        MfKind::Gaussmf => {
            let t = (x - p[1]) / p[0];
            (-0.5 * t * t).exp()
        }
        MfKind::Gauss2mf => {
            let (s1, c1, s2, c2) = (p[0], p[1], p[2], p[3]);
            let y1 = if x <= c1 {
                let t = (x - c1) / s1;
                (-0.5 * t * t).exp()
            } else {
                1.0
            };
            let y2 = if x >= c2 {
                let t = (x - c2) / s2;
                (-0.5 * t * t).exp()
            } else {
                1.0
            };
            y1 * y2
        }
        MfKind::Gbellmf => {
            let (a, b, c) = (p[0], p[1], p[2]);
            let t = (x - c) / a;
            let t2 = t * t;
            if t2 == 0.0 && b == 0.0 {
                0.5
            } else if t2 == 0.0 && b < 0.0 {
                0.0
            } else {
                1.0 / (1.0 + t2.powf(b))
            }
        }
        MfKind::Sigmf => sig(p[0], p[1], x),
        MfKind::Dsigmf => (sig(p[0], p[1], x) - sig(p[2], p[3], x)).abs(),
        MfKind::Psigmf => sig(p[0], p[1], x) * sig(p[2], p[3], x),
        MfKind::Zmf => zmf(p[0], p[1], x),
        MfKind::Smf => smf(p[0], p[1], x),
        MfKind::Pimf => smf(p[0], p[1], x) * zmf(p[2], p[3], x),
        // a = b makes both crisp steps: linzmf 1 for x < a, else 0; linsmf 0 for x < a, else 1.
        MfKind::Linzmf => {
            let (a, b) = (p[0], p[1]);
            if x < a {
                1.0
            } else if x >= b {
                0.0
            } else {
                (b - x) / (b - a)
            }
        }
        MfKind::Linsmf => {
            let (a, b) = (p[0], p[1]);
            if x < a {
                0.0
            } else if x >= b {
                1.0
            } else {
                (x - a) / (b - a)
            }
        }
        MfKind::Constant => p[0],
        MfKind::Linear => p[p.len() - 1],
    }
}
