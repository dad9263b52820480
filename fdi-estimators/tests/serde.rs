//! The `serde` feature: the plain configuration enums round-trip through TOML in snake_case.
#![cfg(feature = "serde")]

use fdi_estimators::{Forgetting, PdPolicy, UpdateForm};
use serde::{Deserialize, Serialize};

#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Table {
    update: UpdateForm,
    pd_policy: PdPolicy,
    forgetting: Forgetting,
}

#[test]
fn enums_read_from_toml_in_snake_case() {
    let t: Table = toml::from_str(
        r#"
        update = "naive_row"
        pd_policy = "repair"
        forgetting = { rate = 20.0 }
        "#,
    )
    .unwrap();
    assert_eq!(
        t,
        Table {
            update: UpdateForm::NaiveRow,
            pd_policy: PdPolicy::Repair,
            forgetting: Forgetting::Rate(20.0),
        }
    );
    // UpdateForm::name()'s spelling is accepted too.
    let t: Table = toml::from_str(
        "update = \"naive-row\"\npd_policy = \"error\"\nforgetting = { factor = 0.98 }",
    )
    .unwrap();
    assert_eq!(t.update, UpdateForm::NaiveRow);
    assert_eq!(t.forgetting, Forgetting::Factor(0.98));
    let t: Table =
        toml::from_str("update = \"symmetric\"\npd_policy = \"error\"\nforgetting = \"none\"")
            .unwrap();
    assert_eq!(t.forgetting, Forgetting::None);
    assert!(
        toml::from_str::<Table>(
            "update = \"Symmetric\"\npd_policy = \"error\"\nforgetting = \"none\""
        )
        .is_err()
    );
}

#[test]
fn enums_round_trip() {
    for update in [
        UpdateForm::Symmetric,
        UpdateForm::Naive,
        UpdateForm::NaiveRow,
    ] {
        for pd_policy in [PdPolicy::Error, PdPolicy::Repair] {
            for forgetting in [
                Forgetting::None,
                Forgetting::Rate(5.0),
                Forgetting::Factor(0.95),
            ] {
                let t = Table {
                    update,
                    pd_policy,
                    forgetting,
                };
                let s = toml::to_string(&t).unwrap();
                assert_eq!(toml::from_str::<Table>(&s).unwrap(), t, "{s}");
            }
        }
    }
}
