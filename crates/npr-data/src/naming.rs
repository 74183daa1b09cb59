//! Natural ordering of file names, so `2.obj` sorts before `10.obj` and `0002.obj` before
//! `0010.obj` (pose files are numbered both with and without leading zeros).

use std::cmp::Ordering;

/// Compares two names piecewise: runs of ASCII digits by numeric value (then by length, so
/// `01` and `1` still order deterministically), everything else byte by byte.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let da = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let db = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (trim_zeros(&a[..da]), trim_zeros(&b[..db]));
                let order = na
                    .len()
                    .cmp(&nb.len())
                    .then_with(|| na.cmp(nb))
                    .then_with(|| da.cmp(&db));
                if order != Ordering::Equal {
                    return order;
                }
                a = &a[da..];
                b = &b[db..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

fn trim_zeros(digits: &[u8]) -> &[u8] {
    let zeros = digits.iter().take_while(|&&c| c == b'0').count();
    &digits[zeros..]
}

/// The first run of ASCII digits in `name` as a number (`cat-07.obj` → 7, `0012.obj` → 12).
pub fn first_number(name: &str) -> Option<u64> {
    let start = name.find(|c: char| c.is_ascii_digit())?;
    let digits: String = name[start..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_sort_by_value() {
        let mut names = vec!["10.obj", "2.obj", "1.obj", "rest.obj", "0003.obj"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["1.obj", "2.obj", "0003.obj", "10.obj", "rest.obj"]);
        assert_eq!(first_number("cat-07.obj"), Some(7));
        assert_eq!(first_number("rest.obj"), None);
    }
}
