//! How the participant's pages name the study's kinds: the singular and plural a sentence
//! uses, the article, the button's label and its keyboard key. Made here, from the study's
//! kind names only, so that the pages, the practice's hints and the browser's scripts (which
//! get these words in their data block) say the same thing for any study file.

use crate::game::Kinds;
use serde::Serialize;

/// The key for waiting; no kind gets it.
pub const WAIT_KEY: char = 'W';

/// One kind as the participant reads it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KindWords {
    /// The kind's name in the study file (what the API and the data say).
    pub kind: String,
    /// "duck", "rubber duck" (an underscore or hyphen reads as a space).
    pub one: String,
    /// "ducks", "boxes", "cherries".
    pub many: String,
    /// "a duck", "an owl".
    pub a: String,
    /// The button's keyboard key: the first letter of the name not taken by an earlier kind
    /// or by waiting, else a digit.
    pub key: char,
}

impl KindWords {
    /// "Duck": the button's and the score sheet's label.
    pub fn label(&self) -> String {
        let mut c = self.one.chars();
        match c.next() {
            Some(f) => f.to_ascii_uppercase().to_string() + c.as_str(),
            None => String::new(),
        }
    }

    /// "1 duck", "3 ducks".
    pub fn count(&self, n: u32) -> String {
        format!("{n} {}", if n == 1 { &self.one } else { &self.many })
    }
}

/// The words of every kind of the study, in the study's order.
pub fn kind_words(kinds: &Kinds) -> Vec<KindWords> {
    let mut taken = vec![WAIT_KEY];
    kinds
        .names()
        .iter()
        .map(|name| {
            let one = name.replace(['_', '-'], " ");
            let letters = name.chars().filter(char::is_ascii_alphanumeric).map(|c| c.to_ascii_uppercase());
            let key = letters.chain('1'..='9').find(|c| !taken.contains(c)).unwrap_or('?');
            taken.push(key);
            KindWords { kind: name.clone(), many: plural(&one), a: article(&one), one, key }
        })
        .collect()
}

/// The words of one kind by its study name (the name itself when the study has no such kind).
pub fn words_of(kinds: &Kinds, kind: &str) -> KindWords {
    kind_words(kinds).into_iter().find(|w| w.kind == kind).unwrap_or_else(|| KindWords { kind: kind.into(), one: kind.into(), many: plural(kind), a: article(kind), key: '?' })
}

/// The English plural of a noun by the regular rules: boxes, dishes, cherries, cups. The
/// last word of a compound takes it ("rubber ducks").
pub fn plural(one: &str) -> String {
    let lower = one.to_ascii_lowercase();
    let consonant_y = lower.ends_with('y') && !lower[..lower.len() - 1].ends_with(['a', 'e', 'i', 'o', 'u']);
    if consonant_y && lower.len() > 1 {
        format!("{}ies", &one[..one.len() - 1])
    } else if ["s", "x", "z", "ch", "sh"].iter().any(|e| lower.ends_with(e)) {
        format!("{one}es")
    } else {
        format!("{one}s")
    }
}

/// "a duck", "an owl".
pub fn article(one: &str) -> String {
    let an = one.chars().next().is_some_and(|c| "aeiouAEIOU".contains(c));
    format!("{} {one}", if an { "an" } else { "a" })
}

/// "a", "a and b", "a, b and c" (with `or` for a choice).
pub fn list(items: &[String], and: &str) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} {and} {last}", init.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plurals_follow_the_regular_rules() {
        let cases = [("duck", "ducks"), ("box", "boxes"), ("glass", "glasses"), ("dish", "dishes"), ("cherry", "cherries"), ("toy", "toys"), ("rubber duck", "rubber ducks")];
        for (one, many) in cases {
            assert_eq!(plural(one), many);
        }
        assert_eq!(article("owl"), "an owl");
        assert_eq!(article("cup"), "a cup");
    }

    #[test]
    fn keys_are_unique_and_never_the_wait_key() {
        let kinds = Kinds::new(["cup", "cherry", "wrench", "c"]).unwrap();
        let keys: Vec<char> = kind_words(&kinds).iter().map(|w| w.key).collect();
        assert_eq!(keys, ['C', 'H', 'R', '1']);
        let w = &kind_words(&Kinds::new(["rubber_duck"]).unwrap())[0];
        assert_eq!((w.one.as_str(), w.many.as_str(), w.a.as_str(), w.label().as_str()), ("rubber duck", "rubber ducks", "a rubber duck", "Rubber duck"));
    }

    #[test]
    fn lists_read_as_english() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert_eq!(list(&s(&["a duck"]), "or"), "a duck");
        assert_eq!(list(&s(&["a duck", "a cup"]), "or"), "a duck or a cup");
        assert_eq!(list(&s(&["2 ducks", "1 cup", "3 plates"]), "and"), "2 ducks, 1 cup and 3 plates");
    }
}
