//! Domain symbols in command-line lists: one escape, `\X`, in every list.
//!
//! SPEC lets a symbol (a variable, value, operator or agent name) be any run of characters
//! other than white space, parentheses and `;`, so a name may hold the very characters that
//! the command line's lists split at: `,` between the items of `--state`, `--goal` and
//! `--faults`, `;` between the goals of `uplan run --goals`, `=` in `V=C`, and `=` `:` `@`
//! `<` `>` inside a fault. In each of these lists a backslash takes the next character
//! literally: `\,` is a comma that separates nothing, `\=` an `=` that splits nothing, `\\`
//! a backslash, and so on for any character. Without a backslash a list means what it
//! always did.
//!
//! A parser splits at the *unescaped* separators, one level at a time ([`split`],
//! [`split_once`], [`rsplit_once`]), and leaves the escapes in the pieces, so that the next
//! level still sees which of its separators are escaped; it [`unescape`]s a piece only once
//! it is a leaf, a name or a number. A lone backslash at the very end escapes nothing and
//! is refused, with its position ([`split`]).
//!
//! A message quotes a name back as the user would type it: [`show`] escapes the backslash
//! and the list's separators, and also the control characters that every message escapes
//! ([`escape_controls`](crate::error::escape_controls)). [`escape`], the exact inverse of
//! [`unescape`], writes a list that is to be read again ([`assignments`]). Text quoted
//! as the user typed it, a whole fault item say, goes through [`quote`]: left as typed
//! unless it holds a control character.

use std::borrow::Cow;

/// The escape character.
const ESC: char = '\\';

/// What separates the items and halves of `--state`, `--goal` (`V=C,...`) and `uplan run
/// --goals` (`V=C,...;V=C,...`): the characters that [`show`] escapes in their messages.
pub const ASSIGNMENTS: &[char] = &[',', '=', ';'];

/// `text`'s characters as they read: (byte offset, character, escaped?), without the
/// backslashes that escape. A lone backslash at the end reads as nothing.
fn chars(text: &str) -> impl Iterator<Item = (usize, char, bool)> + '_ {
    let mut it = text.char_indices();
    std::iter::from_fn(move || {
        let (i, c) = it.next()?;
        if c != ESC {
            return Some((i, c, false));
        }
        it.next().map(|(j, d)| (j, d, true))
    })
}

/// The byte offsets in `text` at which an unescaped `pat` starts.
fn matches<'a>(text: &'a str, pat: &'a str) -> impl Iterator<Item = usize> + 'a {
    chars(text)
        .filter(move |&(i, _, escaped)| !escaped && text[i..].starts_with(pat))
        .map(|(i, _, _)| i)
}

/// Refuse a lone backslash at the end of `text`, saying where it is (in characters,
/// from 1).
fn check(text: &str) -> Result<(), String> {
    let trailing = text.chars().rev().take_while(|&c| c == ESC).count();
    if trailing % 2 == 0 {
        return Ok(());
    }
    Err(format!(
        "a lone '\\' at character {} escapes nothing; write '\\\\' for a backslash",
        text.chars().count()
    ))
}

/// `text` split at every unescaped `sep`, the escapes kept in the pieces. Empty pieces are
/// kept too, for the caller to judge. A lone backslash at the end is an error, which the
/// caller prefixes with the list's name; no piece of a list that passes ends in one.
pub fn split(text: &str, sep: char) -> Result<Vec<&str>, String> {
    check(text)?;
    let mut buf = [0; 4];
    let sep: &str = sep.encode_utf8(&mut buf);
    let mut out = Vec::new();
    let mut start = 0;
    for i in matches(text, sep) {
        out.push(&text[start..i]);
        start = i + sep.len();
    }
    out.push(&text[start..]);
    Ok(out)
}

fn around<'a>(text: &'a str, pat: &str, at: Option<usize>) -> Option<(&'a str, &'a str)> {
    at.map(|i| (&text[..i], &text[i + pat.len()..]))
}

/// `text` split around its first unescaped `pat`.
pub fn split_once<'a>(text: &'a str, pat: &str) -> Option<(&'a str, &'a str)> {
    around(text, pat, matches(text, pat).next())
}

/// `text` split around its last unescaped `pat`.
pub fn rsplit_once<'a>(text: &'a str, pat: &str) -> Option<(&'a str, &'a str)> {
    around(text, pat, matches(text, pat).last())
}

/// Does `text` hold one of `chars` unescaped?
pub fn contains(text: &str, set: &[char]) -> bool {
    chars(text).any(|(_, c, escaped)| !escaped && set.contains(&c))
}

/// `text` without the white space around it. An escaped white space at the end stays, so
/// that trimming never leaves a lone backslash behind.
pub fn trim(text: &str) -> &str {
    let start = text.trim_start();
    let t = start.trim_end();
    let backslashes = t.chars().rev().take_while(|&c| c == ESC).count();
    match start[t.len()..].chars().next() {
        Some(space) if backslashes % 2 == 1 => &start[..t.len() + space.len_utf8()],
        _ => t,
    }
}

/// `text` with every `\X` read as X.
pub fn unescape(text: &str) -> Cow<'_, str> {
    if !text.contains(ESC) {
        return Cow::Borrowed(text);
    }
    Cow::Owned(chars(text).map(|(_, c, _)| c).collect())
}

/// `text` with each character that `esc` writes otherwise written so.
fn rewrite(text: &str, esc: impl Fn(char) -> Option<String>) -> Cow<'_, str> {
    if !text.chars().any(|c| esc(c).is_some()) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        match esc(c) {
            Some(e) => out.push_str(&e),
            None => out.push(c),
        }
    }
    Cow::Owned(out)
}

/// A backslash before `c` if it is the backslash or one of `specials`.
fn escaped(c: char, specials: &[char]) -> Option<String> {
    (c == ESC || specials.contains(&c)).then(|| format!("{ESC}{c}"))
}

/// `name` as a list writes it: a backslash before every backslash and every one of
/// `specials`. [`unescape`] reads it back exactly.
pub fn escape<'a>(name: &'a str, specials: &[char]) -> Cow<'a, str> {
    rewrite(name, |c| escaped(c, specials))
}

/// Is `c` a character that a message must not show as it is: a control character (NUL,
/// ESC, DEL, C1 controls) or a Unicode bidirectional control, which reorders what a
/// terminal shows?
fn control(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{61c}' | '\u{200e}' | '\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `text` as a message quotes it: tab, line feed and carriage return as `\t`, `\n`, `\r`,
/// every other control character as `\u{HEX}` (`\u{0}`, `\u{1b}`), and a backslash and
/// each of `specials` with a backslash before it, so no escape can be mistaken for the
/// characters it stands for and a list's name reads as it is typed.
pub fn show<'a>(text: &'a str, specials: &[char]) -> Cow<'a, str> {
    rewrite(text, |c| match c {
        '\t' => Some("\\t".into()),
        '\n' => Some("\\n".into()),
        '\r' => Some("\\r".into()),
        c if control(c) => Some(format!("\\u{{{:x}}}", c as u32)),
        c => escaped(c, specials),
    })
}

/// `text`, something the user typed, as a message quotes it back: as typed when it holds
/// no control character, so that `kill=a\,b` reads as it was written; [`show`] with no
/// separators when it does, which doubles the backslashes too, so that an escape the
/// message writes cannot be mistaken for one the user typed.
pub fn quote(typed: &str) -> Cow<'_, str> {
    if typed.chars().any(control) {
        show(typed, &[])
    } else {
        Cow::Borrowed(typed)
    }
}

/// `V=C,V=C,...` of `pairs`, escaped so that the command line reads the same names back.
pub fn assignments<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> String {
    pairs
        .into_iter()
        .map(|(v, c)| format!("{}={}", escape(v, ASSIGNMENTS), escape(c, ASSIGNMENTS)))
        .collect::<Vec<_>>()
        .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_keep_separators_in_the_pieces() {
        assert_eq!(split("a,b", ',').unwrap(), ["a", "b"]);
        assert_eq!(split(r"a\,b,c", ',').unwrap(), [r"a\,b", "c"]);
        // `\\,`: an escaped backslash, then a comma that separates.
        assert_eq!(split(r"a\\,b", ',').unwrap(), [r"a\\", "b"]);
        assert_eq!(split(r"a\\\,b", ',').unwrap(), [r"a\\\,b"]);
        assert_eq!(unescape(r"a\,b\\c\=d\x"), r"a,b\c=dx");
        assert!(matches!(unescape("plain"), Cow::Borrowed("plain")));
        assert_eq!(split_once(r"k\=v=c=d", "="), Some((r"k\=v", "c=d")));
        assert_eq!(rsplit_once(r"x@y\@z@3", "@"), Some((r"x@y\@z", "3")));
        assert_eq!(split_once(r"p\<>q<>r", "<>"), Some((r"p\<>q", "r")));
        assert_eq!(split_once(r"p\>q", ">"), None);
        assert!(contains("a:b", &[':']) && !contains(r"a\:b", &[':']));
        // Multi-byte characters, escaped or not.
        assert_eq!(split(r"é,\ü,ß", ',').unwrap(), ["é", r"\ü", "ß"]);
        assert_eq!(unescape(r"\ü"), "ü");
    }

    #[test]
    fn empty_items_are_the_callers_to_judge() {
        assert_eq!(split("", ',').unwrap(), [""]);
        assert_eq!(split(",a,,", ',').unwrap(), ["", "a", "", ""]);
        assert_eq!(split(r"\,", ',').unwrap(), [r"\,"]);
    }

    #[test]
    fn a_lone_trailing_backslash_is_refused_where_it_is() {
        let e = split(r"x=a,y=b\", ',').unwrap_err();
        assert_eq!(
            e,
            r"a lone '\' at character 8 escapes nothing; write '\\' for a backslash"
        );
        assert!(split(r"é\", ',').unwrap_err().contains("character 2"));
        assert!(split(r"a\\", ',').is_ok());
        assert!(split(r"a\\\", ';').is_err());
    }

    #[test]
    fn trimming_keeps_an_escaped_space() {
        assert_eq!(trim("  a b \t"), "a b");
        assert_eq!(trim(r" a\  "), r"a\ ");
        assert_eq!(trim(r" a\\  "), r"a\\");
        assert_eq!(trim(r"a\"), r"a\");
    }

    #[test]
    fn escape_is_the_inverse_of_unescape() {
        for name in ["a,b", r"back\slash", "k=v", "x@y", r"\", "plain", r"\,\\"] {
            let e = escape(name, ASSIGNMENTS);
            assert_eq!(unescape(&e), name, "{e}");
            assert_eq!(split(&e, ',').unwrap().len(), 1, "{e}");
        }
        assert_eq!(escape("a,b=c", ASSIGNMENTS), r"a\,b\=c");
        assert_eq!(escape(r"a\b", &[]), r"a\\b");
        assert_eq!(assignments([("x", "a,b"), (r"y\", "c")]), r"x=a\,b,y\\=c");
    }

    #[test]
    fn typed_text_is_quoted_as_typed_unless_it_holds_a_control() {
        assert_eq!(quote(r"kill=a\,b@2"), r"kill=a\,b@2");
        assert!(matches!(quote("drop=0.5"), Cow::Borrowed(_)));
        assert_eq!(quote("drop=\u{1b}[2J"), r"drop=\u{1b}[2J");
        // With a control present, a typed `\u{1b}` must not read as the ESC beside it.
        assert_eq!(quote("\\u{1b}\u{1b}"), r"\\u{1b}\u{1b}");
        assert_eq!(quote("a\tb\n"), r"a\tb\n");
    }

    #[test]
    fn messages_show_controls_backslashes_and_separators_escaped() {
        assert_eq!(show("a,b\0", &[',']), r"a\,b\u{0}");
        assert_eq!(show("\t\r\n\u{202e}\\", &[]), r"\t\r\n\u{202e}\\");
        assert!(matches!(show("do[a->b] é", &[',']), Cow::Borrowed(_)));
    }
}
