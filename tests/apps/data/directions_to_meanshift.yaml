posevote: 1
predictor: {type: predictor/oracle, params: {directions_only: true}}
voter: {type: voter/meanshift}
