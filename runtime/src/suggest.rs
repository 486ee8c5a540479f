//! "Did you mean …?" suggestions.

/// Longest word a suggestion is computed for; longer ones get none (the
/// edit distance is quadratic in length).
const MAX_WORD: usize = 64;

/// The edit distance between two strings, by characters: insertions,
/// deletions, substitutions and transpositions of neighbours each count one
/// (optimal string alignment, `strsim`'s), so `dnoe` is one edit from `done`.
pub fn distance(a: &str, b: &str) -> usize {
    strsim::osa_distance(a, b)
}

/// `did you mean `…`?` for the candidate closest to `word`, if one is close
/// enough (see [`closest`]): the one wording every suggestion of eima has.
pub fn did_you_mean<S: AsRef<str>>(word: &str, candidates: impl IntoIterator<Item = S>) -> Option<String> {
    let candidates: Vec<S> = candidates.into_iter().collect();
    closest(word, candidates.iter().map(AsRef::as_ref)).map(|c| format!("did you mean `{c}`?"))
}

/// Whether `word` looks like a misspelling of `target`: at most a third of
/// the target's length away (so one-letter names are never typos of each
/// other), computed only for names of at most 64 characters.
pub fn is_typo(word: &str, target: &str) -> bool {
    let n = target.chars().count();
    n <= MAX_WORD && 3 * word.chars().count().abs_diff(n) <= n && 3 * distance(word, target) <= n
}

/// The candidate closest to `word`, if it is close enough to be a likely typo
/// (at most a third of the word's length away, and at most 3 edits). Words
/// longer than 64 characters get no suggestion, and candidates whose length
/// alone rules them out are not compared, so this stays cheap on hostile input.
pub fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let n = word.chars().count();
    if n > MAX_WORD {
        return None;
    }
    let limit = (n / 3).clamp(1, 3);
    candidates
        .into_iter()
        .filter(|c| c.len() <= 4 * MAX_WORD && c.chars().count().abs_diff(n) <= limit)
        .map(|c| (distance(word, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.cmp(b.1)))
        .map(|(_, c)| c.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_typos_not_strangers() {
        assert_eq!(distance("kitten", "sitting"), 3);
        assert_eq!(distance("dnoe", "done"), 1);
        assert_eq!(distance("", "abc"), 3);
        assert_eq!(closest("lift object", ["lift_object", "approach"]).as_deref(), Some("lift_object"));
        assert_eq!(closest("common.timeot", ["common.timeout"]).as_deref(), Some("common.timeout"));
        assert_eq!(closest("grasp", ["approach", "release"]), None);
        assert!(is_typo("traiectory", "trajectory"));
        assert!(!is_typo("s", "h"));
        assert!(!is_typo("state", "hand_shape"));
        // Hostile lengths are not compared at all.
        let long = "a".repeat(40_000);
        assert_eq!(closest(&long, [long.as_str()]), None);
        assert_eq!(closest("abc", [long.as_str()]), None);
    }
}
