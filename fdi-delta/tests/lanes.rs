//! `SecondOrder::regress_lanes` on W runs in lock-step against `regress` run by run: bit for bit,
//! with missing samples in some lanes, every form and both offset modes (issue 13).

use fdi_delta::structure::{NoOffset, Offset, SecondOrder, SecondOrderConfig, WithOffset};
use fdi_traits::{Delta, DirectForm, Form, Lanes, ModelStructure, Real, Shift};

fn signal(lane: usize, k: usize) -> (f64, f64) {
    let t = k as f64 * 1e-4;
    let u = ((lane as f64 + 1.0) * 37.0 * t).sin()
        + if (k / 20 + lane).is_multiple_of(3) {
            1.0
        } else {
            -1.0
        };
    let y = 1e-5 * ((lane as f64 + 2.0) * 11.0 * t).cos();
    // lane-dependent dropouts: NaN in u or y
    if (k + 7 * lane).is_multiple_of(97) {
        (f64::NAN, y)
    } else if (k + 3 * lane).is_multiple_of(131) {
        (u, f64::INFINITY)
    } else {
        (u, y)
    }
}

fn check<T: Real, F: Form, O: Offset, const W: usize>(tm: Option<f64>)
where
    nalgebra::DefaultAllocator: fdi_traits::ParamAlloc<O::Np3>,
{
    let s = SecondOrder::<T, F, O>::new(SecondOrderConfig {
        tm,
        ..Default::default()
    })
    .unwrap();
    let np = if O::ON { 4 } else { 3 };
    let mut lanes = fdi_delta::structure::SecondOrderState::<Lanes<T, W>>::zero();
    let mut one: Vec<_> = (0..W).map(|_| s.init_state()).collect();
    for k in 0..3000 {
        let mut u = Lanes::<T, W>::splat(T::zero());
        let mut y = u;
        for l in 0..W {
            let (a, b) = signal(l, k);
            u.0[l] = T::lit(a);
            y.0[l] = T::lit(b);
        }
        let (phi, ok) = s.regress_lanes(&mut lanes, u, y);
        for (l, st) in one.iter_mut().enumerate() {
            let reg = s.regress(st, k as u64, u.0[l], y.0[l]);
            assert_eq!(ok >> l & 1 == 1, reg.y.is_finite(), "mask lane {l} k {k}");
            for i in 0..np {
                assert_eq!(
                    phi[i].0[l].to_f64().to_bits(),
                    reg.phi[i].to_f64().to_bits(),
                    "φ{i} lane {l} k {k}"
                );
            }
        }
    }
}

#[test]
fn lanes_are_the_scalar_runs() {
    let tm = Some(0.033 / 7.0);
    check::<f64, Delta, NoOffset, 4>(tm);
    check::<f64, Delta, NoOffset, 8>(tm);
    check::<f64, Shift, WithOffset, 4>(tm);
    check::<f64, DirectForm, NoOffset, 2>(None);
    check::<f32, Delta, WithOffset, 8>(None);
}

#[cfg(feature = "fixed")]
#[test]
fn fixed_point_lanes_are_the_scalar_runs() {
    check::<fdi_traits::fixed::Q31, Delta, NoOffset, 4>(Some(0.033 / 7.0));
}
