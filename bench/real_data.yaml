# Every shared Metzler estimate (../shared/data/metzler beside the checkout),
# both methods; the PNGs hold the autocorrelation in their top-left 127 x 127.
#   iic batch --manifest bench/real_data.yaml --out OUT/cond
#   iic batch --manifest bench/real_data.yaml --set reconstruct.condition=false --out OUT/raw
set: ['reconstruct.methods=[hio, dip]']
items:
  - autocorr: ../../shared/data/metzler/SubsampledData/*.png
    roi: 0,0,127,127
  - autocorr: ../../shared/data/metzler/SimData/*letterL.png
    roi: 0,0,127,127
  - autocorr: ../../shared/data/metzler/SimData/*letterN.png
    roi: 0,0,127,127
