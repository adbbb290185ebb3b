//! Double-double arithmetic for the tests' high-precision references.

/// A double-double number `hi + lo` (Dekker; Bailey's QD library): about 106 bits.
#[derive(Clone, Copy, Debug)]
pub struct Dd(pub f64, pub f64);

pub fn quick_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd(s, b - (s - a))
}

pub fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    Dd(s, (a - (s - bb)) + (b - bb))
}

pub fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    Dd(p, a.mul_add(b, -p))
}

impl Dd {
    pub fn add(self, o: Dd) -> Dd {
        let s = two_sum(self.0, o.0);
        quick_two_sum(s.0, s.1 + self.1 + o.1)
    }
    pub fn mul(self, o: Dd) -> Dd {
        let p = two_prod(self.0, o.0);
        quick_two_sum(p.0, p.1 + self.0 * o.1 + self.1 * o.0)
    }
    pub fn div(self, d: f64) -> Dd {
        let q1 = self.0 / d;
        let r = self.add(two_prod(q1, d).neg());
        quick_two_sum(q1, r.0 / d)
    }
    pub fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
}
