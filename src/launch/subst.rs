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

/// One piece of a word: literal text or a substitution.
#[derive(Debug, Clone, PartialEq)]
pub enum Piece {
    Lit(String),
    Sub { kind: String, args: Vec<Word> },
}

/// A word: pieces concatenated after evaluation.
pub type Word = Vec<Piece>;

/// What substitutions are evaluated against.
pub trait Lookup {
    /// A launch configuration (`arg` / `let` / command-line `name:=value`).
    fn var(&self, name: &str) -> Option<String>;
    /// The names of the defined launch configurations, for error messages.
    fn var_names(&self) -> Vec<String>;
    /// An environment variable as the launch sees it (process environment plus `set_env`).
    fn env(&self, name: &str) -> Option<String>;
    /// The directory of the spec file.
    fn dirname(&self) -> String;
}

const SUPPORTED: &str = "supported: $(var NAME), $(env NAME), $(env NAME DEFAULT), $(dirname)";

struct Parser {
    c: Vec<char>,
    i: usize,
}

impl Parser {
    fn peek(&self) -> Option<char> {
        self.c.get(self.i).copied()
    }
    fn at_sub(&self) -> bool {
        self.peek() == Some('$') && self.c.get(self.i + 1) == Some(&'(')
    }

    /// After `$(`: reads the kind and the arguments up to the matching `)`.
    fn sub(&mut self) -> Result<Piece, String> {
        let start = self.i;
        let mut words = self.words(true)?;
        if words.is_empty() {
            return Err("empty substitution `$()`".into());
        }
        let kind = match words.remove(0).as_slice() {
            [Piece::Lit(k)] => k.clone(),
            _ => {
                let raw: String = self.c[start..self.i - 1].iter().collect();
                return Err(format!("the kind of substitution `$({raw})` must be a plain word ({SUPPORTED})"));
            }
        };
        Ok(Piece::Sub { kind, args: words })
    }

    /// Whitespace-separated words with quoting; `in_sub` ends at an unquoted `)`.
    fn words(&mut self, in_sub: bool) -> Result<Vec<Word>, String> {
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
                    return Err("unterminated `$(` (missing `)`)".into());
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
                        None => return Err("unterminated single quote".into()),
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
                        None => return Err("unterminated double quote".into()),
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
pub fn parse_text(s: &str) -> Result<Word, String> {
    let mut p = Parser { c: s.chars().collect(), i: 0 };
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
pub fn split_words(s: &str) -> Result<Vec<Word>, String> {
    Parser { c: s.chars().collect(), i: 0 }.words(false)
}

/// Evaluates a word.
pub fn eval(word: &[Piece], ctx: &dyn Lookup) -> Result<String, String> {
    let mut out = String::new();
    for p in word {
        match p {
            Piece::Lit(s) => out.push_str(s),
            Piece::Sub { kind, args } => out.push_str(&eval_sub(kind, args, ctx)?),
        }
    }
    Ok(out)
}

fn eval_sub(kind: &str, args: &[Word], ctx: &dyn Lookup) -> Result<String, String> {
    let vals = args.iter().map(|a| eval(a, ctx)).collect::<Result<Vec<_>, _>>()?;
    match (kind, vals.as_slice()) {
        ("var", [name]) => ctx.var(name).ok_or_else(|| {
            let known = ctx.var_names();
            format!(
                "undefined launch argument '{name}' in `$(var {name})` (defined at this point: {})",
                if known.is_empty() { "none".to_string() } else { known.join(", ") }
            )
        }),
        ("var", _) => Err(format!("`$(var ...)` takes exactly one name, got {}", vals.len())),
        ("env", [name]) => ctx.env(name).ok_or_else(|| {
            format!("environment variable '{name}' is not set (use `$(env {name} DEFAULT)` for a fallback)")
        }),
        ("env", [name, default]) => Ok(ctx.env(name).unwrap_or_else(|| default.clone())),
        ("env", _) => Err(format!("`$(env ...)` takes a name and an optional default, got {} words", vals.len())),
        ("dirname", []) => Ok(ctx.dirname()),
        ("dirname", _) => Err("`$(dirname)` takes no arguments".into()),
        ("eval", _) => Err(format!("`$(eval ...)` is not supported by swarm launch ({SUPPORTED})")),
        (k, _) => Err(format!("unsupported substitution `$({k} ...)` ({SUPPORTED})")),
    }
}

/// Evaluates a plain field.
pub fn subst_text(s: &str, ctx: &dyn Lookup) -> Result<String, String> {
    eval(&parse_text(s)?, ctx)
}

/// Splits and evaluates a command line.
pub fn subst_words(s: &str, ctx: &dyn Lookup) -> Result<Vec<String>, String> {
    split_words(s)?.iter().map(|w| eval(w, ctx)).collect()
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
        fn var(&self, n: &str) -> Option<String> {
            self.0.get(n).map(|s| s.to_string())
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
        assert!(subst_text("$(env NOPE)", &ctx()).unwrap_err().contains("'NOPE' is not set"));
    }

    #[test]
    fn errors() {
        assert!(subst_text("$(var zz)", &ctx()).unwrap_err().contains("undefined launch argument 'zz'"));
        assert!(subst_text("$(eval 1+1)", &ctx()).unwrap_err().contains("not supported"));
        assert!(subst_text("$(find-pkg-share x)", &ctx()).unwrap_err().contains("unsupported substitution"));
        assert!(subst_text("$(var a", &ctx()).unwrap_err().contains("unterminated"));
        assert!(split_words("'abc").unwrap_err().contains("unterminated single quote"));
        assert!(split_words("\"abc").unwrap_err().contains("unterminated double quote"));
        assert!(subst_text("$()", &ctx()).unwrap_err().contains("empty"));
    }

    #[test]
    fn quoting_for_display() {
        assert_eq!(shell_quote("--x=1"), "--x=1");
        assert_eq!(shell_quote("echo a; b"), "'echo a; b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
    }
}
