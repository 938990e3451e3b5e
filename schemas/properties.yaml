# The clothing property label schema: the 11 properties of Yuan et al., ICRA 2018, Table I,
# with the class counts implied by the chance column of Table II (chance = 1 / classes).
#
# Notes on fidelity to the paper:
# - Fuzziness: Table I lists three classes (0 not fuzzy, 1 a little fuzzy, 2 a lot fuzzy) under the heading
#   "Fuzziness (4)", and Table II gives chance 0.25, i.e. four classes. We keep four; the fourth, "very
#   fuzzy", is OUR name: the paper never prints it. Table I also gives "dress shirt" as the example for both class 0 and class 1; we
#   keep the paper's text as printed.
# - The five binary properties (softness, stretchiness, durability, woolen, wind-proof) have no class
#   names or examples in the paper; the class names below are ours (0 = the property is absent).
# - Keys are what the CLI accepts (`clothcli label 42 textile=denim`: unique prefixes work too).
#
# Changing anything below changes the schema's content hash; labels carry the hash they were made under.
schema: clothcli-properties
version: 1
properties:
  - key: thickness
    name: Thickness
    kind: ordinal
    classes:
      - {key: very_thin, name: very thin, example: crepe dress}
      - {key: thin, name: thin, example: T-shirt}
      - {key: thick, name: thick, example: sweater}
      - {key: very_thick, name: very thick, example: woolen coat}
      - {key: extra_thick, name: extra thick, example: down coat}
  - key: smoothness
    name: Smoothness
    kind: ordinal
    classes:
      - {key: very_smooth, name: very smooth, example: satin}
      - {key: smooth, name: smooth, example: dress shirt}
      - {key: normal, name: normal, example: sweater}
      - {key: not_smooth, name: not smooth, example: fleece}
      - {key: rough, name: rough, example: woven polo}
  - key: fuzziness
    name: Fuzziness
    kind: ordinal
    classes:
      - {key: not_fuzzy, name: not fuzzy, example: dress shirt}
      - {key: a_little_fuzzy, name: a little fuzzy, example: dress shirt}
      - {key: a_lot_fuzzy, name: a lot fuzzy, example: terry robe}
      - {key: very_fuzzy, name: very fuzzy, example: null, note: "not in Table I; added so the count matches Table II's chance of 0.25"}
  - key: softness
    name: Softness
    kind: binary
    classes:
      - {key: not_soft, name: not soft, example: null}
      - {key: soft, name: soft, example: null}
  - key: stretchiness
    name: Stretchiness
    kind: binary
    classes:
      - {key: not_stretchy, name: not stretchy, example: null}
      - {key: stretchy, name: stretchy, example: null}
  - key: durability
    name: Durability
    kind: binary
    classes:
      - {key: not_durable, name: not durable, example: null}
      - {key: durable, name: durable, example: null}
  - key: woolen
    name: Woolen
    kind: binary
    classes:
      - {key: not_woolen, name: not woolen, example: null}
      - {key: woolen, name: woolen, example: null}
  - key: wind_proof
    name: Wind-proof
    kind: binary
    classes:
      - {key: not_wind_proof, name: not wind-proof, example: null}
      - {key: wind_proof, name: wind-proof, example: null}
  - key: season
    name: Season
    kind: categorical
    classes:
      - {key: all_season, name: all season, example: satin pajama}
      - {key: summer, name: summer, example: crepe top}
      - {key: spring_fall, name: spring/fall, example: denim pants}
      - {key: winter, name: winter, example: cable sweater}
  - key: textile_type
    name: Textile type
    kind: categorical
    classes:
      - {key: cotton, name: cotton, example: null}
      - {key: satin, name: satin, example: null}
      - {key: polyester, name: polyester, example: null}
      - {key: denim, name: denim, example: null}
      - {key: garbardine, name: garbardine, example: null, note: "spelled as in the paper (gabardine)"}
      - {key: broadcloth, name: broad cloth, example: null}
      - {key: parka, name: parka, example: null}
      - {key: leather, name: leather, example: null}
      - {key: crepe, name: crepe, example: null}
      - {key: corduroy, name: corduroy, example: null}
      - {key: velvet, name: velvet, example: null}
      - {key: flannel, name: flannel, example: null}
      - {key: fleece, name: fleece, example: null}
      - {key: hairy, name: hairy, example: null}
      - {key: wool, name: wool, example: null}
      - {key: knit, name: knit, example: null}
      - {key: net, name: net, example: null}
      - {key: suit, name: suit, example: null}
      - {key: woven, name: woven, example: null}
      - {key: other, name: other, example: null}
  - key: washing_method
    name: Washing method
    kind: categorical
    classes:
      - {key: machine_warm, name: machine wash warm, example: null}
      - {key: machine_cold, name: machine wash cold, example: null}
      - {key: machine_cold_gentle, name: "machine wash cold with gentle cycles", example: null}
      - {key: machine_cold_gentle_no_tumble, name: "machine wash cold, gentle cycles, no tumble dry", example: null}
      - {key: hand_wash, name: hand wash, example: null}
      - {key: dry_clean, name: dry clean, example: null}
