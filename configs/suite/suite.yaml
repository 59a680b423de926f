# The object suite (issue 40; docs/suite.md says why each object is here). Fixed before any tuning: tune only on
# `split: dev`; `test` objects are only reported. scripts/suite.sh trains one model per object with the recipe
# (--budget demo | 2h) and evaluates it on a held-out set rendered with another seed.
# Per object:
#   name    the asset's name in models.json
#   assets  bundled (assets/) or fetched (scripts/fetch-assets' cache, $YK6D_ASSETS or ~/.cache/yk6d/assets)
#   views   how it is seen: upright | handheld | any (generator key `views`, configs/generate.yaml)
#   size    > 0: rendered at this diameter (m; generator key target_size), 0: its real size
#   split   dev | test
#   kinds   what it stands for: flat, continuous, discrete, near_symmetric, untextured, elongated, small, large
objects:
  - name: woodToy
    assets: bundled
    views: upright
    size: 0
    split: dev
    kinds: [near_symmetric]
  - name: tetrapak
    assets: bundled
    views: upright
    size: 0
    split: test
    kinds: [near_symmetric]
  - name: cardGame
    assets: fetched
    views: handheld
    size: 0
    split: dev
    kinds: [flat]
  - name: comb
    assets: fetched
    views: handheld
    size: 0
    split: dev
    kinds: [flat, elongated, untextured]
  - name: iphone
    assets: bundled
    views: handheld
    size: 0
    split: test
    kinds: [flat]
  - name: housePuzzle
    assets: fetched
    views: handheld
    size: 0
    split: test
    kinds: [flat, untextured]
  - name: ruler
    assets: fetched
    views: handheld
    size: 0
    split: test
    kinds: [flat, elongated, untextured]
  - name: mamadeira
    assets: bundled
    views: upright
    size: 0
    split: dev
    kinds: [continuous]
  - name: desklamp
    assets: bundled
    views: upright
    size: 0
    split: test
    kinds: [continuous, untextured, large]
  - name: butter
    assets: fetched
    views: upright
    size: 0
    split: dev
    kinds: [discrete, untextured]
  - name: box
    assets: fetched
    views: any
    size: 0
    split: test
    kinds: [discrete, untextured, large]
  - name: textMarker
    assets: fetched
    views: any
    size: 0
    split: dev
    kinds: [elongated, untextured]
  - name: cissors_swap
    assets: fetched
    views: any
    size: 0
    split: test
    kinds: [elongated, untextured]
  - name: cupcake
    assets: fetched
    views: upright
    size: 0.06
    split: dev
    kinds: [small]
  - name: cosmeticsPot
    assets: fetched
    views: upright
    size: 0.07
    split: test
    kinds: [small, untextured, near_symmetric]
  - name: kitchenaid
    assets: bundled
    views: upright
    size: 0
    split: dev
    kinds: [large]
  - name: teddyBear
    assets: bundled
    views: any
    size: 0
    split: test
    kinds: [large]
  - name: fireExtinguisher
    assets: fetched
    views: upright
    size: 0
    split: test
    kinds: [near_symmetric, large]
