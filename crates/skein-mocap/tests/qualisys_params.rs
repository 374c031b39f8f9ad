//! 6D parameters XML and poses: names round-trip through the writer and the parser, a document
//! in QTM's shape reads right, any text parses or fails without a panic, and 6D bodies round-trip
//! through poses.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_mocap::qualisys::{Body6d, XmlError, body_names, six_d_parameters_xml};
use skein_types::{UnitQuaternion, Vec3};

/// The shape of QTM's answer to `GetParameters 6D` at protocol 1.25 (after the qualisys_cpp_sdk
/// test data): the mesh's `<Name>` is not the body's.
const QTM_6D: &str = r#"<?xml version="1.0"?>
<QTM_Parameters_Ver_1.25>
    <The_6D>
        <!-- two bodies -->
        <Body>
            <Name>cf1</Name>
            <Enabled>true</Enabled>
            <Color R="0" G="255" B="0"/>
            <MaximumResidual>20.000000</MaximumResidual>
            <Filter Preset="No filter"/>
            <Mesh>
                <Name>Arqus.obj</Name>
                <Position X="0.000000" Y="0.000000" Z="0.000000"/>
            </Mesh>
            <Points>
                <Point X="-67.9" Y="29.8" Z="-1.5" Virtual="0" PhysicalId="0" Name="a > b"/>
            </Points>
        </Body>
        <Body>
            <Name>R&amp;D <![CDATA[<drone>]]></Name>
        </Body>
        <Body><Enabled>false</Enabled></Body>
    </The_6D>
</QTM_Parameters_Ver_1.25>
"#;

/// Protocol 1.20 and older: a `<Bodies>` count and no root-level version in the 6D part.
const QTM_6D_OLD: &str = "<QTM_Parameters_Ver_1.19><The_6D><Bodies>1</Bodies>\
    <Body><Name>old</Name><RGBColor>255</RGBColor><Point><X>1</X><Y>2</Y><Z>3</Z></Point></Body>\
    </The_6D></QTM_Parameters_Ver_1.19>";

#[test]
fn qtm_documents_read_right() {
    assert_eq!(body_names(QTM_6D).unwrap(), ["cf1", "R&D <drone>", ""]);
    assert_eq!(body_names(QTM_6D_OLD).unwrap(), ["old"]);
    assert_eq!(body_names("<QTM_Parameters_Ver_1.25><General/></QTM_Parameters_Ver_1.25>").unwrap(), [""; 0]);
}

#[test]
fn malformed_documents_are_typed_errors() {
    assert_eq!(body_names("<a><!-- x"), Err(XmlError::Unterminated("comment")));
    assert_eq!(body_names("<a></b>"), Err(XmlError::Mismatched { open: "a".into(), found: "b".into() }));
    assert_eq!(body_names("<a><b>"), Err(XmlError::Unclosed("b".into())));
    assert_eq!(body_names("< >"), Err(XmlError::EmptyTag));
    assert_eq!(body_names("<a x='>"), Err(XmlError::Unterminated("tag")));
    assert_eq!(body_names(&"<a>".repeat(100)), Err(XmlError::TooDeep));
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_&<>\"'. é-]{1,16}".prop_map(|s| s.trim().to_string()).prop_filter("non-empty", |s| !s.is_empty())
}

proptest! {
    #[test]
    fn names_round_trip(names in prop::collection::vec(name(), 0..8), minor in 21u32..30) {
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let xml = six_d_parameters_xml((1, minor), &refs);
        prop_assert_eq!(body_names(&xml).unwrap(), names);
    }

    #[test]
    fn any_text_parses_or_fails(s in "\\PC{0,200}") {
        let _ = body_names(&s);
    }

    #[test]
    fn xml_like_text_parses_or_fails(parts in prop::collection::vec(prop_oneof![
        Just("<The_6D>"), Just("</The_6D>"), Just("<Body>"), Just("</Body>"), Just("<Name>"), Just("</Name>"),
        Just("<!--"), Just("-->"), Just("<![CDATA["), Just("]]>"), Just("<?"), Just("?>"), Just("&amp;"),
        Just("&#x41;"), Just("&#99999999;"), Just("&"), Just("<x a='>'/>"), Just("\""), Just("é"), Just("<"),
        Just(">"), Just("/>"), Just("text"),
    ], 0..40)) {
        let _ = body_names(&parts.concat());
    }

    #[test]
    fn bodies_round_trip_through_poses(
        axis in prop::array::uniform3(-1.0f64..1.0),
        angle in -3.1f64..3.1,
        pos in prop::array::uniform3(-20.0f64..20.0),
    ) {
        let q = UnitQuaternion::from_scaled_axis(Vec3::from(axis).normalize() * angle);
        prop_assume!(q.coords.iter().all(|v| v.is_finite()));
        let p = Vec3::from(pos);
        let b = Body6d::from_pose(&p, &q);
        let (p2, q2) = b.pose().unwrap();
        prop_assert!((p2 - p).norm() < 1e-5, "{} vs {}", p2, p);
        prop_assert!(q2.angle_to(&q) < 1e-5);
    }
}
