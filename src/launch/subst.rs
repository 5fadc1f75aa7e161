//! Substitutions (`$(var NAME)`, `$(env NAME [DEFAULT])`, `$(dirname)`) and the quote-aware splitter
//! used for a node's `args` / `ros_args`.
//!
//! Two ways of reading a string:
//! * [`parse_text`]: a plain field (`exec`, `name`, a param value, ...): literal text with `$(...)`
//!   substitutions, no quote processing, no splitting.
//! * [`split_words`]: a command line (`args`, `ros_args`): split on whitespace with shell-like quoting.
//!   `'...'` is literal (no substitution inside), `"..."` allows `$(...)` and the escapes `\"`, `\\`,
//!   `\$`, a backslash outside quotes escapes the next character. Splitting happens *before*
//!   substitution, so a value with spaces stays one argument. No shell is ever involved.
//!
//! The arguments inside `$(...)` are read like a command line, so `$(env NAME 'a default')` works and
//! substitutions nest (`$(var $(var which))`).
//!
//! Bounds: substitutions nest at most [`MAX_SUBST_DEPTH`] deep (checked while parsing, so the parser's
//! recursion is bounded), and one evaluated field (one string, or all words of one command line
//! together) is at most [`MAX_VALUE_BYTES`]: evaluation stops as soon as a result would exceed it and
//! reports the full size, measured without building it.

use coverage_core::config::LoadError;
use std::sync::Arc;

/// One piece of a word: literal text or a substitution.
#[derive(Debug, Clone, PartialEq)]
pub enum Piece {
    Lit(String),
    Sub { kind: String, args: Vec<Word> },
}

/// A word: pieces concatenated after evaluation.
pub type Word = Vec<Piece>;

/// How deep `$(...)` may nest inside `$(...)`.
pub const MAX_SUBST_DEPTH: usize = 16;
/// The largest evaluated field: one string value, or all words of one `args` / `ros_args` together.
pub const MAX_VALUE_BYTES: usize = 64 * 1024;

/// What substitutions are evaluated against.
pub trait Lookup {
    /// A launch configuration (`arg` / `let` / `for_each` / command-line `name:=value`).
    fn var(&self, name: &str) -> Option<&str>;
    /// The names of the defined launch configurations, for error messages.
    fn var_names(&self) -> Vec<String>;
    /// An environment variable as the launch sees it (process environment plus `set_env`).
    fn env(&self, name: &str) -> Option<String>;
    /// The directory of the spec file.
    fn dirname(&self) -> String;
    /// The number of robots of scenario `scenario` in the config file `config`.
    fn scenario_robots(&self, config: &str, scenario: &str) -> Result<usize, ConfigLookupError>;
    /// `allocation.regions` of the config file `config`.
    fn allocation_regions(&self, config: &str) -> Result<usize, ConfigLookupError>;
}

/// Why `$(scenario_robots ...)` or `$(allocation_regions ...)` has no value; `config` is the
/// path as written. Clone, so that a config read once answers every later lookup the same.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ConfigLookupError {
    #[error("cannot read config {config}: {error}")]
    Unreadable { config: String, error: Arc<std::io::Error> },
    #[error("config {config} is not a regular file")]
    NotAFile { config: String },
    #[error("config {config} is {bytes} bytes, above the limit of {}", super::MAX_CONFIG_BYTES)]
    TooBig { config: String, bytes: u64 },
    /// The file is not a valid config (the error names the file and the field).
    #[error(transparent)]
    Load(Arc<LoadError>),
    /// `known` are the config's scenario names.
    #[error("config {config} has no scenario '{scenario}' (it has: {})", known.join(", "))]
    NoScenario { config: String, scenario: String, known: Vec<String> },
    #[error("config {config}: scenario '{scenario}' names no robot set")]
    NoRobotSet { config: String, scenario: String },
    #[error(
        "{config}: allocation.regions is auto (chosen per scenario and start): pass regions:=L to the launch spec"
    )]
    AutoRegions { config: String },
}

/// Why a field does not parse or evaluate.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SubstError {
    /// `at` is the character index of the `$(` (0-based), `depth` its depth.
    #[error("substitutions nested more than {MAX_SUBST_DEPTH} deep (`$(` at character {at} is at depth {depth})")]
    TooDeep { at: usize, depth: usize },
    #[error("empty substitution `$()`")]
    Empty,
    /// `text` is what stands between `$(` and `)`.
    #[error("the kind of substitution `$({text})` must be a plain word ({SUPPORTED})")]
    KindNotPlain { text: String },
    #[error("unterminated `$(` (missing `)`)")]
    UnterminatedSub,
    #[error("unterminated single quote")]
    UnterminatedSingleQuote,
    #[error("unterminated double quote")]
    UnterminatedDoubleQuote,
    /// One evaluated value is `bytes` long (measured, not built).
    #[error("expands to {bytes} bytes, above the limit of {MAX_VALUE_BYTES} bytes per value")]
    ValueTooBig { bytes: u64 },
    /// The words of a command line together are `bytes` long.
    #[error("the words expand to {bytes} bytes, above the limit of {MAX_VALUE_BYTES} bytes per value")]
    WordsTooBig { bytes: u64 },
    /// Word `word` (1-based) of a command line failed.
    #[error("word {word}: {error}")]
    InWord { word: usize, error: Box<SubstError> },
    /// `defined` are the launch configurations defined at this point.
    #[error(
        "undefined launch argument '{name}' in `$(var {name})` (defined at this point: {})",
        if defined.is_empty() { "none".to_string() } else { defined.join(", ") }
    )]
    UndefinedVar { name: String, defined: Vec<String> },
    #[error("`$(var ...)` takes exactly one name, got {got}")]
    VarArgs { got: usize },
    #[error("environment variable '{name}' is not set (use `$(env {name} DEFAULT)` for a fallback)")]
    EnvUnset { name: String },
    #[error("`$(env ...)` takes a name and an optional default, got {got} words")]
    EnvArgs { got: usize },
    #[error("`$(dirname)` takes no arguments")]
    DirnameArgs,
    #[error("`$(scenario_robots CONFIG SCENARIO)` takes a config file and a scenario name, got {got} words")]
    ScenarioRobotsArgs { got: usize },
    #[error("`$(allocation_regions CONFIG)` takes a config file, got {got} words")]
    AllocationRegionsArgs { got: usize },
    /// `kind` is `scenario_robots` or `allocation_regions`.
    #[error("`$({kind} ...)`: {error}")]
    Config { kind: &'static str, error: ConfigLookupError },
    #[error("`$(eval ...)` is not supported by swarm launch ({SUPPORTED})")]
    Eval,
    #[error("unsupported substitution `$({kind} ...)` ({SUPPORTED})")]
    Unsupported { kind: String },
}

const SUPPORTED: &str = "supported: $(var NAME), $(env NAME), $(env NAME DEFAULT), $(dirname), \
                         $(scenario_robots CONFIG SCENARIO), $(allocation_regions CONFIG)";

struct Parser {
    c: Vec<char>,
    i: usize,
    /// `$(` open at this point.
    depth: usize,
}

impl Parser {
    fn peek(&self) -> Option<char> {
        self.c.get(self.i).copied()
    }
    fn at_sub(&self) -> bool {
        self.peek() == Some('$') && self.c.get(self.i + 1) == Some(&'(')
    }

    /// After `$(`: reads the kind and the arguments up to the matching `)`.
    fn sub(&mut self) -> Result<Piece, SubstError> {
        let start = self.i;
        if self.depth >= MAX_SUBST_DEPTH {
            return Err(SubstError::TooDeep { at: start.saturating_sub(2), depth: self.depth + 1 });
        }
        self.depth += 1;
        let words = self.words(true);
        self.depth -= 1;
        let mut words = words?;
        if words.is_empty() {
            return Err(SubstError::Empty);
        }
        let kind = match words.remove(0).as_slice() {
            [Piece::Lit(k)] => k.clone(),
            _ => {
                let text: String = self.c[start..self.i - 1].iter().collect();
                return Err(SubstError::KindNotPlain { text });
            }
        };
        Ok(Piece::Sub { kind, args: words })
    }

    /// Whitespace-separated words with quoting; `in_sub` ends at an unquoted `)`.
    fn words(&mut self, in_sub: bool) -> Result<Vec<Word>, SubstError> {
        let mut words = Vec::new();
        let mut cur: Word = Vec::new();
        let mut lit = String::new();
        let mut in_word = false;
        fn flush(lit: &mut String, cur: &mut Word) {
            if !lit.is_empty() {
                cur.push(Piece::Lit(std::mem::take(lit)));
            }
        }
        loop {
            let Some(ch) = self.peek() else {
                if in_sub {
                    return Err(SubstError::UnterminatedSub);
                }
                break;
            };
            if in_sub && ch == ')' {
                self.i += 1;
                break;
            }
            if ch.is_whitespace() {
                self.i += 1;
                if in_word {
                    flush(&mut lit, &mut cur);
                    words.push(std::mem::take(&mut cur));
                    in_word = false;
                }
                continue;
            }
            in_word = true;
            if self.at_sub() {
                self.i += 2;
                flush(&mut lit, &mut cur);
                cur.push(self.sub()?);
                continue;
            }
            self.i += 1;
            match ch {
                '\'' => loop {
                    match self.peek() {
                        None => return Err(SubstError::UnterminatedSingleQuote),
                        Some('\'') => {
                            self.i += 1;
                            break;
                        }
                        Some(c) => {
                            lit.push(c);
                            self.i += 1;
                        }
                    }
                },
                '"' => loop {
                    if self.at_sub() {
                        self.i += 2;
                        flush(&mut lit, &mut cur);
                        cur.push(self.sub()?);
                        continue;
                    }
                    match self.peek() {
                        None => return Err(SubstError::UnterminatedDoubleQuote),
                        Some('"') => {
                            self.i += 1;
                            break;
                        }
                        Some('\\') if matches!(self.c.get(self.i + 1), Some('"' | '\\' | '$')) => {
                            lit.push(self.c[self.i + 1]);
                            self.i += 2;
                        }
                        Some(c) => {
                            lit.push(c);
                            self.i += 1;
                        }
                    }
                },
                '\\' => match self.peek() {
                    Some(c) => {
                        lit.push(c);
                        self.i += 1;
                    }
                    None => lit.push('\\'),
                },
                c => lit.push(c),
            }
        }
        if in_word {
            flush(&mut lit, &mut cur);
            words.push(cur);
        }
        Ok(words)
    }
}

/// Parses a plain field: literal text and `$(...)` substitutions.
pub fn parse_text(s: &str) -> Result<Word, SubstError> {
    let mut p = Parser { c: s.chars().collect(), i: 0, depth: 0 };
    let mut out = Vec::new();
    let mut lit = String::new();
    while let Some(ch) = p.peek() {
        if p.at_sub() {
            p.i += 2;
            if !lit.is_empty() {
                out.push(Piece::Lit(std::mem::take(&mut lit)));
            }
            out.push(p.sub()?);
        } else {
            lit.push(ch);
            p.i += 1;
        }
    }
    if !lit.is_empty() {
        out.push(Piece::Lit(lit));
    }
    Ok(out)
}

/// Splits a command line into words (see the module docs for the quoting rules).
pub fn split_words(s: &str) -> Result<Vec<Word>, SubstError> {
    Parser { c: s.chars().collect(), i: 0, depth: 0 }.words(false)
}

/// Evaluates a word; a result above [`MAX_VALUE_BYTES`] is an error giving its full size.
pub fn eval(word: &[Piece], ctx: &dyn Lookup) -> Result<String, SubstError> {
    let mut out = String::new();
    for (k, p) in word.iter().enumerate() {
        let s = match p {
            Piece::Lit(s) => std::borrow::Cow::Borrowed(s.as_str()),
            Piece::Sub { kind, args } => std::borrow::Cow::Owned(eval_sub(kind, args, ctx)?),
        };
        if out.len() + s.len() > MAX_VALUE_BYTES {
            let rest = measure(&word[k + 1..], ctx);
            return Err(SubstError::ValueTooBig { bytes: ((out.len() + s.len()) as u64).saturating_add(rest) });
        }
        out.push_str(&s);
    }
    Ok(out)
}

/// The length `eval` would give, without building it (a substitution that fails counts as 0; nested
/// arguments such as a `$(var ...)` name are bounded by [`MAX_VALUE_BYTES`] themselves).
fn measure(word: &[Piece], ctx: &dyn Lookup) -> u64 {
    word.iter()
        .map(|p| match p {
            Piece::Lit(s) => s.len() as u64,
            Piece::Sub { kind, args } if kind == "var" && args.len() == 1 => {
                eval(&args[0], ctx).ok().and_then(|n| ctx.var(&n).map(str::len)).unwrap_or(0) as u64
            }
            Piece::Sub { kind, args } => eval_sub(kind, args, ctx).map_or(0, |s| s.len() as u64),
        })
        .fold(0u64, u64::saturating_add)
}

fn count(kind: &'static str, v: Result<usize, ConfigLookupError>) -> Result<String, SubstError> {
    v.map(|n| n.to_string()).map_err(|error| SubstError::Config { kind, error })
}

fn eval_sub(kind: &str, args: &[Word], ctx: &dyn Lookup) -> Result<String, SubstError> {
    let vals = args.iter().map(|a| eval(a, ctx)).collect::<Result<Vec<_>, _>>()?;
    let got = vals.len();
    match (kind, vals.as_slice()) {
        ("var", [name]) => ctx
            .var(name)
            .map(str::to_string)
            .ok_or_else(|| SubstError::UndefinedVar { name: name.clone(), defined: ctx.var_names() }),
        ("var", _) => Err(SubstError::VarArgs { got }),
        ("env", [name]) => ctx.env(name).ok_or_else(|| SubstError::EnvUnset { name: name.clone() }),
        ("env", [name, default]) => Ok(ctx.env(name).unwrap_or_else(|| default.clone())),
        ("env", _) => Err(SubstError::EnvArgs { got }),
        ("dirname", []) => Ok(ctx.dirname()),
        ("dirname", _) => Err(SubstError::DirnameArgs),
        ("scenario_robots", [config, scenario]) => count("scenario_robots", ctx.scenario_robots(config, scenario)),
        ("scenario_robots", _) => Err(SubstError::ScenarioRobotsArgs { got }),
        ("allocation_regions", [config]) => count("allocation_regions", ctx.allocation_regions(config)),
        ("allocation_regions", _) => Err(SubstError::AllocationRegionsArgs { got }),
        ("eval", _) => Err(SubstError::Eval),
        (k, _) => Err(SubstError::Unsupported { kind: k.to_string() }),
    }
}

/// Evaluates a plain field.
pub fn subst_text(s: &str, ctx: &dyn Lookup) -> Result<String, SubstError> {
    eval(&parse_text(s)?, ctx)
}

/// Splits and evaluates a command line; all its words together are at most [`MAX_VALUE_BYTES`].
pub fn subst_words(s: &str, ctx: &dyn Lookup) -> Result<Vec<String>, SubstError> {
    let words = split_words(s)?;
    let mut out = Vec::with_capacity(words.len());
    let mut total = 0usize;
    for (k, w) in words.iter().enumerate() {
        let v = eval(w, ctx).map_err(|e| SubstError::InWord { word: k + 1, error: Box::new(e) })?;
        total += v.len();
        if total > MAX_VALUE_BYTES {
            let rest: u64 = words[k + 1..].iter().map(|w| measure(w, ctx)).fold(0, u64::saturating_add);
            return Err(SubstError::WordsTooBig { bytes: (total as u64).saturating_add(rest) });
        }
        out.push(v);
    }
    Ok(out)
}

/// Quotes a word for display as a shell would need it (display only: nothing is run through a shell).
pub fn shell_quote(s: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || "-_./:=,+@%^".contains(c);
    if !s.is_empty() && s.chars().all(safe) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    struct Ctx(BTreeMap<&'static str, &'static str>);
    impl Lookup for Ctx {
        fn var(&self, n: &str) -> Option<&str> {
            self.0.get(n).copied()
        }
        fn var_names(&self) -> Vec<String> {
            self.0.keys().map(|s| s.to_string()).collect()
        }
        fn env(&self, n: &str) -> Option<String> {
            (n == "HOME").then(|| "/home/u".to_string())
        }
        fn dirname(&self) -> String {
            "/specs".into()
        }
        fn scenario_robots(&self, config: &str, scenario: &str) -> Result<usize, ConfigLookupError> {
            (config, scenario).eq(&("c.yaml", "s")).then_some(6).ok_or_else(|| ConfigLookupError::NoScenario {
                config: config.into(),
                scenario: scenario.into(),
                known: vec!["s".into()],
            })
        }
        fn allocation_regions(&self, config: &str) -> Result<usize, ConfigLookupError> {
            (config == "c.yaml").then_some(3).ok_or_else(|| ConfigLookupError::NotAFile { config: config.into() })
        }
    }

    fn ctx() -> Ctx {
        Ctx([("a", "x y"), ("which", "a"), ("n", "3")].into_iter().collect())
    }

    #[test]
    fn splits_with_quotes_and_substitutions() {
        let w =
            subst_words(r#"-c 'echo $0; exec cat' --v=$(var a) "q $(var n)\"" a\ b '' $(var $(var which))"#, &ctx());
        assert_eq!(
            w.unwrap(),
            vec!["-c", "echo $0; exec cat", "--v=x y", "q 3\"", "a b", "", "x y"]
                .into_iter()
                .map(String::from)
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn env_and_dirname() {
        assert_eq!(subst_text("$(env HOME)/$(env NOPE 'd e')|$(dirname)", &ctx()).unwrap(), "/home/u/d e|/specs");
        assert!(subst_text("$(env NOPE)", &ctx()).unwrap_err().to_string().contains("'NOPE' is not set"));
    }

    #[test]
    fn errors() {
        let err = |s: &str| subst_text(s, &ctx()).unwrap_err().to_string();
        assert!(err("$(var zz)").contains("undefined launch argument 'zz'"));
        assert!(err("$(eval 1+1)").contains("not supported"));
        assert!(err("$(find-pkg-share x)").contains("unsupported substitution"));
        assert!(err("$(var a").contains("unterminated"));
        assert!(split_words("'abc").unwrap_err().to_string().contains("unterminated single quote"));
        assert!(split_words("\"abc").unwrap_err().to_string().contains("unterminated double quote"));
        assert!(subst_text("$()", &ctx()).unwrap_err().to_string().contains("empty"));
    }

    #[test]
    fn config_substitutions() {
        assert_eq!(subst_text("$(scenario_robots c.yaml s)/$(allocation_regions c.yaml)", &ctx()).unwrap(), "6/3");
        let e = subst_text("$(scenario_robots c.yaml x)", &ctx()).unwrap_err().to_string();
        assert!(e.contains("`$(scenario_robots ...)`: config c.yaml has no scenario 'x' (it has: s)"), "{e}");
        assert!(subst_text("$(scenario_robots c.yaml)", &ctx()).unwrap_err().to_string().contains("got 1 words"));
        assert!(subst_text("$(allocation_regions)", &ctx()).unwrap_err().to_string().contains("got 0 words"));
    }

    #[test]
    fn nesting_depth_is_bounded() {
        let nest = |d: usize| format!("{}which{}", "$(var ".repeat(d), ")".repeat(d));
        // $(var which) = a, $(var a) = "x y": depth 2 evaluates; depth 16 is parsed (then fails on a name).
        assert_eq!(subst_text(&nest(2), &ctx()).unwrap(), "x y");
        let e = subst_text(&nest(MAX_SUBST_DEPTH), &ctx()).unwrap_err().to_string();
        assert!(e.contains("undefined launch argument"), "{e}");
        let e = subst_text(&nest(MAX_SUBST_DEPTH + 1), &ctx()).unwrap_err().to_string();
        assert!(e.contains("nested more than 16 deep"), "{e}");
        let e = split_words(&format!("a {}", nest(200_000))).unwrap_err().to_string();
        assert!(e.contains("at depth 17"), "{e}");
    }

    #[test]
    fn expanded_size_is_bounded_and_reported() {
        let big = "z".repeat(MAX_VALUE_BYTES);
        struct Big(String);
        impl Lookup for Big {
            fn var(&self, _: &str) -> Option<&str> {
                Some(&self.0)
            }
            fn var_names(&self) -> Vec<String> {
                Vec::new()
            }
            fn env(&self, _: &str) -> Option<String> {
                None
            }
            fn dirname(&self) -> String {
                String::new()
            }
            fn scenario_robots(&self, _: &str, _: &str) -> Result<usize, ConfigLookupError> {
                Ok(0)
            }
            fn allocation_regions(&self, _: &str) -> Result<usize, ConfigLookupError> {
                Ok(0)
            }
        }
        let c = Big(big);
        assert_eq!(subst_text("$(var b)", &c).unwrap().len(), MAX_VALUE_BYTES);
        // 1000 copies: the size is computed (1000 × 65536 + 999 commas), not built.
        let text = vec!["$(var b)"; 1000].join(",");
        let e = subst_text(&text, &c).unwrap_err().to_string();
        assert!(e.contains(&format!("expands to {} bytes", 1000 * MAX_VALUE_BYTES + 999)), "{e}");
        let e = subst_words("$(var b) $(var b) x", &c).unwrap_err().to_string();
        assert!(e.contains(&format!("the words expand to {} bytes", 2 * MAX_VALUE_BYTES + 1)), "{e}");
    }

    #[test]
    fn quoting_for_display() {
        assert_eq!(shell_quote("--x=1"), "--x=1");
        assert_eq!(shell_quote("echo a; b"), "'echo a; b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
    }
}
