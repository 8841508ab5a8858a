posevote: 1
preprocess: {num_points: 0.5, sed: 3}
predictor: {type: predictor/oracel}
voter: {type: voter/wvwv, params: {top_k: -1}}
solver: {type: solver/kabsch}
